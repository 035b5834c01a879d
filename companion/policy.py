"""The policy file (DESIGN.md): a trained PPO actor that numpy alone can run.

One ``.npz`` file, loaded with ``allow_pickle=False``:

=====================  ==============================================================
key                    content
=====================  ==============================================================
``format``             ``"vsqp-policy-v1"``
``layout``             observation layout name (``companion.observation.LAYOUTS``)
``activation``         hidden activation: ``tanh`` or ``relu``
``w0, b0, w1, ...``    actor layers, ``w`` shaped (out, in); the last one is the
                       action mean (3 outputs in [-1, 1] after clipping)
``obs_mean, obs_var``  observation normalisation (SB3 VecNormalize running stats)
``obs_clip, obs_eps``  ``clip((obs - mean) / sqrt(var + eps), -clip, clip)``
``accel_limit``        the action scaling it was trained with, m/s^2 N E D
``config_digest``      SHA-256 of the resolved training config
``config_json``        the resolved training config, for the record
``log_std``            optional: the actor's trained log standard deviation (3 values),
                       not used here; ``vsqp-train --resume FILE`` explores with it
``horizontal``         optional: who flies N and E, ``policy`` (absent: the network)
                       or ``pd-v1`` (``companion.observation.horizontal_pd``; the
                       network's N and E outputs are ignored). Since 2026-12-16.
``trim_rel_pos_m``     optional: the network's horizontal trim, m N E (absent: zero).
                       The network is shown the relative position plus the trim, so
                       the offset from the pad centre that it settles at (measured by
                       ``python -m training.trim``) falls on the centre. Since 2026-12-17.
``base``               optional: a guidance law the action is added to (the command is
                       the law's acceleration plus the action's, clipped), ``none``
                       (absent) or ``crest-hold-v1`` (``companion.observation.BASE_LAWS``).
                       Since 2026-12-18.
``descent``            optional: flight laws for the vertical over a calm deck's first
                       metres and a predictable deck's touchdown, ``none`` (absent),
                       ``calm-fast-v1``, ``wave-dock-v1``, ``wave-dock-v2``,
                       ``wave-dock-v3``, ``wave-dock-v4``, ``wave-dock-v5``, or a chain
                       such as ``calm-fast-v1+wave-dock-v5``
                       (``companion.observation.DESCENT_LAWS``). Not trained; set by
                       ``python -m training.descent``. Since 2026-12-18 (later; the
                       dock since its tenth session, version 2 since the
                       eleventh).
=====================  ==============================================================

The forward pass is SB3's deterministic ``predict``: normalise, MLP, action mean,
clip to [-1, 1]. A file whose layout or action scaling the companion does not
provide, or that holds an entry the table does not name (one that would change how it
flies, read by a later companion), is refused with a :class:`PolicyFileError` naming the
file and the problem.
"""

from __future__ import annotations

import re
import tokenize
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.observation import (
    ACCEL_LIMIT_NED_M_S2,
    ACTION_DIM,
    REL_POS,
    check_base,
    check_descent,
    check_horizontal,
    get_layout,
)

FORMAT = "vsqp-policy-v1"
KEYS = frozenset(
    ("format", "layout", "activation", "obs_mean", "obs_var", "obs_clip", "obs_eps", "accel_limit")
    + ("config_digest", "config_json", "log_std", "horizontal", "trim_rel_pos_m", "base", "descent")
)
"""Every entry of the module's table but the layers; a file with another is refused."""
LAYER_KEY = re.compile(r"[wb][0-9]+")
ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}
SHIPPED_POLICY = Path(__file__).resolve().parent / "policies" / "default.npz"
TRIM_LIMIT_M = 0.5  # a larger horizontal trim is not a trim: the file is refused
NO_TRIM = (0.0, 0.0)


class PolicyFileError(ValueError):
    """A policy file that cannot be used; the message names the file."""


@dataclass(frozen=True)
class Policy:
    """A loaded actor. ``act`` maps observations ``(N, obs_dim)`` to actions ``(N, 3)``."""

    layout: str
    activation: str
    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_clip: float
    obs_eps: float
    config_digest: str = ""
    config_json: str = "{}"
    path: str = ""
    log_std: np.ndarray | None = None
    """The trained exploration noise (files since 2026-12-16), for a fine-tune; None if absent."""
    horizontal: str = "policy"
    """Who flies north and east (``companion.observation.HORIZONTAL_LAWS``)."""
    trim_rel_pos_m: tuple[float, float] = NO_TRIM
    """Added to the relative position N and E the network is shown (the module's table)."""
    base: str = "none"
    """The guidance law the action is added to (``companion.observation.BASE_LAWS``)."""
    descent: str = "none"
    """The flight laws of the descent (``companion.observation.DESCENT_LAWS``)."""

    def __post_init__(self) -> None:
        try:
            check_horizontal(self.horizontal)
            check_base(self.base, self.layout, self.horizontal)
            check_descent(self.descent, self.layout)
        except ValueError as exc:
            raise PolicyFileError(f"{self.path}: {exc}") from None
        size = get_layout(self.layout).size
        if self.weights[0].shape[1] != size or self.obs_mean.shape != (size,) or self.obs_var.shape != (size,):
            raise PolicyFileError(f"{self.path}: network input does not match layout {self.layout} ({size} values)")
        if self.weights[-1].shape[0] != ACTION_DIM:
            raise PolicyFileError(f"{self.path}: network has {self.weights[-1].shape[0]} outputs, need {ACTION_DIM}")
        for w, b, w_next in zip(self.weights, self.biases, (*self.weights[1:], None), strict=True):
            if b.shape != (w.shape[0],) or (w_next is not None and w_next.shape[1] != w.shape[0]):
                raise PolicyFileError(f"{self.path}: layer shapes do not chain")
        if self.log_std is not None and self.log_std.shape != (ACTION_DIM,):
            raise PolicyFileError(f"{self.path}: log_std has shape {self.log_std.shape}, need ({ACTION_DIM},)")
        arrays = (*self.weights, *self.biases, self.obs_mean, self.obs_var)
        if self.log_std is not None:
            arrays = (*arrays, self.log_std)
        if not all(np.all(np.isfinite(a)) for a in arrays) or np.any(self.obs_var < 0):
            raise PolicyFileError(f"{self.path}: non-finite weights or normalisation")
        trim = np.asarray(self.trim_rel_pos_m, dtype=np.float64)
        if trim.shape != (2,) or not np.all(np.abs(trim) <= TRIM_LIMIT_M):  # NaN fails the test too
            why = f"trim_rel_pos_m {trim.tolist()} is not 2 values within {TRIM_LIMIT_M} m"
            raise PolicyFileError(f"{self.path}: {why}")
        object.__setattr__(self, "trim_rel_pos_m", (float(trim[0]), float(trim[1])))
        centre = self.obs_mean.copy()  # the input the normalisation subtracts, the trim folded in
        centre[REL_POS][:2] -= trim
        object.__setattr__(self, "_centre", centre)
        object.__setattr__(self, "_inv_std", 1.0 / np.sqrt(self.obs_var + self.obs_eps))
        object.__setattr__(self, "_act", ACTIVATIONS[self.activation])

    @property
    def identity(self) -> str:
        """Which policy flies: its training config's digest, its trim and its descent law where
        it has them (a trimmed file's network flies the same, elsewhere over the pad)."""
        out = self.config_digest
        if self.trim_rel_pos_m != NO_TRIM:
            n, e = self.trim_rel_pos_m
            out += f" trim {n:+.4f} {e:+.4f}"
        if self.descent != "none":
            out += f" descent {self.descent}"
        return out

    @property
    def obs_centre(self) -> np.ndarray:
        """What :meth:`normalise` subtracts: ``obs_mean`` with the trim folded in."""
        return self._centre.copy()

    @property
    def obs_size(self) -> int:
        return self.obs_mean.shape[0]

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        """The network's input: the trimmed observation, normalised and clipped."""
        x = (np.asarray(obs, dtype=np.float64) - self._centre) * self._inv_std
        return np.clip(x, -self.obs_clip, self.obs_clip)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions in [-1, 1] for observations ``(N, obs_dim)`` (or one)."""
        x = self.normalise(np.atleast_2d(obs))
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = x @ w.T + b
            if i < last:
                x = self._act(x)
        return np.clip(x, -1.0, 1.0)


def save_policy(path: str | Path, policy: Policy) -> Path:
    """Write a policy file atomically (temp file in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT),
        "layout": np.array(policy.layout),
        "activation": np.array(policy.activation),
        "obs_mean": policy.obs_mean,
        "obs_var": policy.obs_var,
        "obs_clip": np.array(policy.obs_clip),
        "obs_eps": np.array(policy.obs_eps),
        "accel_limit": ACCEL_LIMIT_NED_M_S2,
        "config_digest": np.array(policy.config_digest),
        "config_json": np.array(policy.config_json),
        "horizontal": np.array(policy.horizontal),
    }
    if policy.base != "none":
        arrays["base"] = np.array(policy.base)
    if policy.descent != "none":
        arrays["descent"] = np.array(policy.descent)
    if policy.trim_rel_pos_m != NO_TRIM:
        arrays["trim_rel_pos_m"] = np.asarray(policy.trim_rel_pos_m, dtype=np.float64)
    if policy.log_std is not None:
        arrays["log_std"] = np.asarray(policy.log_std, dtype=np.float32)
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases, strict=True)):
        arrays[f"w{i}"] = w.astype(np.float32)
        arrays[f"b{i}"] = b.astype(np.float32)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    tmp.replace(path)
    return path


def load_policy(path: str | Path = SHIPPED_POLICY) -> Policy:
    """Read and check a policy file; any problem is a PolicyFileError naming the file."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, zlib.error, EOFError, KeyError) as exc:
        raise PolicyFileError(f"{path}: not a readable policy file ({exc})") from None
    except (SyntaxError, tokenize.TokenError) as exc:  # numpy parses an array's header as a Python literal
        raise PolicyFileError(f"{path}: not a readable policy file (a broken array header: {exc})") from None
    unknown = sorted(k for k in data if k not in KEYS and not LAYER_KEY.fullmatch(k))
    if unknown:  # a key this companion does not know may change how the file flies: refused, not ignored
        raise PolicyFileError(
            f"{path}: unknown entries {', '.join(unknown)} (this companion reads {FORMAT} as of 2026-12-18)"
        )
    try:
        fmt = str(data["format"])
        if fmt != FORMAT:
            raise PolicyFileError(f"{path}: format {fmt!r}, this companion reads {FORMAT!r}")
        layout = str(data["layout"])
        try:
            get_layout(layout)
        except ValueError:
            raise PolicyFileError(f"{path}: unknown observation layout {layout!r}") from None
        activation = str(data["activation"])
        if activation not in ACTIVATIONS:
            raise PolicyFileError(f"{path}: unknown activation {activation!r}")
        if not np.allclose(data["accel_limit"], ACCEL_LIMIT_NED_M_S2):
            raise PolicyFileError(
                f"{path}: trained with action limits {data['accel_limit'].tolist()} m/s^2, "
                f"the companion scales with {ACCEL_LIMIT_NED_M_S2.tolist()}"
            )
        n_layers = sum(1 for k in data if k.startswith("w") and k[1:].isdigit())
        if n_layers == 0:
            raise PolicyFileError(f"{path}: no network layers")
        weights = tuple(data[f"w{i}"].astype(np.float64) for i in range(n_layers))
        biases = tuple(data[f"b{i}"].astype(np.float64) for i in range(n_layers))
        return Policy(
            layout=layout,
            activation=activation,
            weights=weights,
            biases=biases,
            obs_mean=data["obs_mean"].astype(np.float64),
            obs_var=data["obs_var"].astype(np.float64),
            obs_clip=float(data["obs_clip"]),
            obs_eps=float(data["obs_eps"]),
            config_digest=str(data["config_digest"]),
            config_json=str(data["config_json"]),
            path=str(path),
            log_std=data["log_std"].astype(np.float64) if "log_std" in data else None,
            horizontal=str(data["horizontal"]) if "horizontal" in data else "policy",
            base=str(data["base"]) if "base" in data else "none",
            descent=str(data["descent"]) if "descent" in data else "none",
            trim_rel_pos_m=tuple(np.atleast_1d(data["trim_rel_pos_m"]).tolist())
            if "trim_rel_pos_m" in data
            else NO_TRIM,
        )
    except KeyError as exc:
        raise PolicyFileError(f"{path}: missing entry {exc.args[0]!r}") from None
    except (ValueError, IndexError) as exc:
        if isinstance(exc, PolicyFileError):
            raise
        raise PolicyFileError(f"{path}: malformed policy file ({exc})") from None
