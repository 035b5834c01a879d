"""`vsqp-train`: PPO (stable-baselines3) on the batched landing VecEnv, from one YAML file.

    vsqp-train --config training/configs/final.yaml [--out runs/final] [--resume CKPT]
               [--total-timesteps N] [--seed K]
    vsqp-train --config training/configs/shipped.chain.yaml [--out runs/shipped] [--seed K]

A chain file lists configs trained one after the other, each resuming from the policy file
of the one before (:mod:`training.chain`): the shipped policy's recipe in one command.

The YAML holds three blocks, each a typed dataclass with defaults; unknown keys are
rejected naming the key and the file:

- ``env``: :class:`training.env.EnvConfig` (ship scenarios, observation layout, the
  ``reward`` block, episode limits, ...).
- ``ppo``: :class:`PPOConfig` (SB3 PPO hyperparameters, network, normalisation).
- ``run``: :class:`RunConfig` (budget, seed, checkpoints, evaluation).

The run directory gets ``config.yaml`` (resolved), ``command.txt``, ``tb/``
(TensorBoard), ``checkpoints/``, ``model.zip`` + ``vecnormalize.pkl``, the exported
numpy ``policy.npz`` and ``eval.json`` (the DESIGN.md summary per scenario).

``--resume`` continues a model. If the config's observation layout is longer than the
model's (each layout extends the one before, ``companion.observation``), the model is
*widened*: a fresh PPO of the config whose networks are the old ones, with zero weights
on the new inputs, so it starts out acting exactly as the old policy; the new inputs'
normalisation is measured on the env (:func:`widen`).

``--resume`` also takes a policy file (``.npz``, e.g. the shipped
``companion/policies/default.npz``), which holds the actor and its observation
normalisation but no critic: the model gets the file's actor and a fresh critic, which
learns alone for ``run.critic_warmup_steps`` (the actor frozen) before both train
(:func:`from_policy_file`). A fresh clone can so fine-tune the shipped policy; with
``ppo.log_std_init`` -1 such a fine-tune fell into the hover trap, with -2 it held
(``docs/training_log.md``).

``run.warm_start: pid-rel`` starts a fresh run from an actor that imitates a baseline
guidance law (behaviour cloning on ``run.warm_start_steps`` steps of the law flying the
training env), then lets the critic learn alone as for a policy file, then PPO
(:func:`warm_start`): a way round the hover trap that a random actor falls into.

``run.trim_episodes`` above zero trims the export (:mod:`training.trim`): the offset from
the pad centre its network settles at, measured on that many episodes of each training
ship, is written into the file, so the network settles on the centre. A policy file's
trim is folded into the observation normalisation when ``--resume`` starts from it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pickle
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from companion.observation import LAYOUTS, get_layout
from training.env import EnvConfig, env_config, make_vec_env
from vsqp_common.config import strict_from_dict
from vsqp_common.files import write_json_atomic, write_text_atomic


class ConfigError(ValueError):
    """A training config that cannot be used; the message names the file."""


@dataclass(frozen=True)
class PPOConfig:
    """SB3 PPO settings. Large minibatches and few epochs keep SB3's update cheap."""

    n_envs: int = 256
    n_steps: int = 64
    batch_size: int = 4096
    n_epochs: int = 5
    learning_rate: float = 3e-4
    final_learning_rate: float | None = None  # linear schedule down to this, if set
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    net_arch: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    log_std_init: float = -0.5
    normalize_obs: bool = True
    normalize_reward: bool = True
    clip_obs: float = 10.0

    def __post_init__(self) -> None:
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"activation must be tanh or relu, got {self.activation!r}")
        if (self.n_envs * self.n_steps) % self.batch_size:
            raise ValueError("n_envs * n_steps must be a multiple of batch_size")


@dataclass(frozen=True)
class Stage:
    """A curriculum stage: train ``timesteps`` more steps with these reward settings
    (keys of RewardConfig) replacing the env's reward, and these domain-randomisation
    settings (``STAGE_ENV_KEYS`` of EnvConfig) replacing the env's; stages run in order."""

    timesteps: int
    reward: dict[str, Any] = field(default_factory=dict)
    env: dict[str, Any] = field(default_factory=dict)


# What a stage may change in the env: randomisation ranges, not the episode's shape.
STAGE_ENV_KEYS = frozenset(
    {
        "model_gain_spread",
        "model_lag_max_s",
        "obs_delay_s",
        "accel_age_s",
        "action_delay_s",
        "action_loss",
        "beacon_loss",
        "gust_m_s2",
    }
)


def stage_env(base: EnvConfig, stage: Stage) -> EnvConfig:
    """The env of a stage: ``base`` with the stage's reward and randomisation settings."""
    unknown = set(stage.env) - STAGE_ENV_KEYS
    if unknown:
        raise ConfigError(
            f"stage env: {', '.join(sorted(unknown))} cannot change in a stage"
            f" (only {', '.join(sorted(STAGE_ENV_KEYS))})"
        )
    reward = replace(base.reward, **stage.reward)
    return env_config(base, **stage.env, reward=asdict(reward))


@dataclass(frozen=True)
class RunConfig:
    total_timesteps: int = 5_000_000  # of the first stage (all of it without stages)
    seed: int = 0
    torch_threads: int = 1
    checkpoint_every: int = 1_000_000  # env steps between checkpoints (0: none)
    eval_episodes: int = 200
    eval_scenarios: tuple[str, ...] = ("paper",)
    eval_seed: int = 1_000_000  # evaluation episodes never share seeds with training
    stages: tuple[Stage, ...] = ()  # curriculum after the first stage (see Stage)
    critic_warmup_steps: int = 1_000_000  # from a policy file or a warm start: env steps the new critic learns alone
    # A fresh run's actor first imitates a guidance law (behaviour cloning; see warm_start):
    warm_start: str | None = None  # the law: pid-rel or pid-abs (None: a random actor, as PPO starts)
    warm_start_steps: int = 250_000  # env steps of the law's flying to imitate
    warm_start_epochs: int = 20  # passes of the fit over them
    trim_episodes: int = 0  # >0: the export is trimmed (training.trim) on this many episodes per training ship

    def __post_init__(self) -> None:
        from companion.guidance import BASELINES

        if self.warm_start is not None and self.warm_start not in BASELINES:
            raise ValueError(f"warm_start must be one of {', '.join(BASELINES)}, got {self.warm_start!r}")
        if self.trim_episodes < 0:
            raise ValueError(f"trim_episodes must be 0 (no trim) or more, got {self.trim_episodes}")


@dataclass(frozen=True)
class TrainConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    run: RunConfig = field(default_factory=RunConfig)

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


def train_config(data: dict[str, Any] | None, name: str = "<config>") -> TrainConfig:
    """A TrainConfig from a YAML-style dict; errors name ``name`` and the bad key."""
    data = dict(data or {})
    unknown = set(data) - {"env", "ppo", "run"}
    if unknown:
        raise ConfigError(f"{name}: unknown top-level key(s): {', '.join(sorted(unknown))} (use env, ppo, run)")
    try:
        env = env_config(data.get("env") or {})
    except ValueError as exc:
        raise ConfigError(f"{name}: env: {exc}") from None
    blocks = {}
    for key, cls in (("ppo", PPOConfig), ("run", RunConfig)):
        blocks[key] = strict_from_dict(cls, data.get(key), f"{name}: {key}", ConfigError)
        if key == "run":
            from training.rewards import RewardConfig

            for stage in blocks[key].stages:
                try:
                    RewardConfig(**{**asdict(env.reward), **dict(stage.reward)})  # unknown keys fail here
                    stage_env(env, stage)
                except (TypeError, ValueError, ConfigError) as exc:
                    raise ConfigError(f"{name}: run: stages: {exc}") from None
    if env.base != "none" and blocks["run"].warm_start is not None:
        raise ConfigError(
            f"{name}: run: warm_start ({blocks['run'].warm_start}) imitates a whole law's command; "
            f"with env.base {env.base} the network flies a residual on it"
        )
    return TrainConfig(env=env, **blocks)


def load_train_config(path: str | Path) -> TrainConfig:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if data is not None and not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping with env, ppo, run")
    return train_config(data, str(path))


def normalisation_stats(model_zip: Path) -> Path:
    """The VecNormalize file saved beside a model: ``model_vecnormalize_N_steps.pkl`` for
    a checkpoint ``model_N_steps.zip``, ``vecnormalize.pkl`` for a final ``model.zip``."""
    if model_zip.name == "model.zip":
        stats = model_zip.with_name("vecnormalize.pkl")
    else:
        stats = model_zip.with_name(model_zip.name.replace("model_", "model_vecnormalize_", 1).replace(".zip", ".pkl"))
    if not model_zip.exists() or not stats.exists():
        raise ConfigError(f"{model_zip}: cannot resume, need the model and its normalisation {stats.name}")
    return stats


def _linear(start: float, end: float):
    return lambda progress_remaining: end + (start - end) * progress_remaining


def _actor_linears(model) -> list:
    """The actor's linear layers in order, the action head last (the policy file's layers)."""
    return [m for m in model.policy.mlp_extractor.policy_net if hasattr(m, "weight")] + [model.policy.action_net]


def export_policy(model, vecnorm, cfg: TrainConfig, path: Path):
    """SB3 PPO actor + VecNormalize stats -> the numpy policy file."""
    from companion.policy import Policy, save_policy

    linears = _actor_linears(model)
    size = model.observation_space.shape[0]
    if vecnorm is not None and vecnorm.norm_obs:
        mean, var = vecnorm.obs_rms.mean, vecnorm.obs_rms.var
        clip, eps = float(vecnorm.clip_obs), float(vecnorm.epsilon)
    else:  # identity normalisation, clip far outside the declared bounds
        mean, var, clip, eps = np.zeros(size), np.ones(size), 1e9, 0.0
    policy = Policy(
        layout=cfg.env.observation,
        activation=cfg.ppo.activation,
        weights=tuple(lin.weight.detach().cpu().numpy().astype(np.float64) for lin in linears),
        biases=tuple(lin.bias.detach().cpu().numpy().astype(np.float64) for lin in linears),
        obs_mean=np.asarray(mean, dtype=np.float64),
        obs_var=np.asarray(var, dtype=np.float64),
        obs_clip=clip,
        obs_eps=eps,
        config_digest=cfg.digest(),
        config_json=json.dumps(cfg.to_dict(), sort_keys=True),
        log_std=model.policy.log_std.detach().cpu().numpy().astype(np.float64),
        horizontal=cfg.env.horizontal,
        base=cfg.env.base,
    )
    save_policy(path, policy)
    return policy


def evaluate_policy_file(policy_path: Path, cfg: TrainConfig) -> list[dict[str, Any]]:
    from training.evaluate import run_episodes, scenario_config, summarise

    out = []
    for scenario in cfg.run.eval_scenarios if cfg.run.eval_episodes else ():  # 0: not evaluated (a chain's inner stage)
        env = scenario_config(scenario, cfg.env.without_faults())
        infos, _ = run_episodes(f"ppo:{policy_path}", env, cfg.run.eval_episodes, cfg.run.eval_seed)
        out.append(summarise(infos, guidance=f"ppo:{policy_path}", scenario=scenario, seed=cfg.run.eval_seed))
    return out


def _new_normalisation(venv, ppo: PPOConfig):
    from stable_baselines3.common.vec_env import VecNormalize

    return VecNormalize(
        venv, norm_obs=ppo.normalize_obs, norm_reward=ppo.normalize_reward, clip_obs=ppo.clip_obs, gamma=ppo.gamma
    )


def _new_model(vec, cfg: TrainConfig, out: Path):
    import torch
    from stable_baselines3 import PPO

    ppo = cfg.ppo
    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[ppo.activation]
    lr = ppo.learning_rate if ppo.final_learning_rate is None else _linear(ppo.learning_rate, ppo.final_learning_rate)
    return PPO(
        "MlpPolicy",
        vec,
        n_steps=ppo.n_steps,
        batch_size=ppo.batch_size,
        n_epochs=ppo.n_epochs,
        learning_rate=lr,
        gamma=ppo.gamma,
        gae_lambda=ppo.gae_lambda,
        clip_range=ppo.clip_range,
        ent_coef=ppo.ent_coef,
        vf_coef=ppo.vf_coef,
        max_grad_norm=ppo.max_grad_norm,
        target_kl=ppo.target_kl,
        policy_kwargs={
            "net_arch": {"pi": list(ppo.net_arch), "vf": list(ppo.net_arch)},
            "activation_fn": activation,
            "log_std_init": ppo.log_std_init,
        },
        tensorboard_log=str(out / "tb"),
        seed=cfg.run.seed,
        device="cpu",
        verbose=0,
    )


POLICY_FILE_RMS_COUNT = 1e7  # weight of a policy file's normalisation against new samples (a long run's)


def from_policy_file(path: Path, venv, cfg: TrainConfig, out: Path):
    """A fresh model and normalisation for ``venv`` whose actor and observation
    normalisation are the policy file's, so it acts exactly as the file does, and whose
    critic has learnt alone (the actor frozen) for ``cfg.run.critic_warmup_steps``. It
    explores with the file's trained ``log_std`` where the file has one (exports since
    2026-12-16), else with ``ppo.log_std_init``.

    A config layout that extends the file's widens it as :func:`widen` does a model:
    zero weights on the new inputs, whose normalisation is measured over
    ``env.max_steps`` steps of the env flown by the file (whole episodes, so an input
    that grows through an episode, as ``elapsed_s``, shows its range)."""
    import torch

    from companion.policy import NO_TRIM, PolicyFileError, load_policy

    try:
        policy = load_policy(path)
    except PolicyFileError as exc:
        raise ConfigError(str(exc)) from None
    hidden = tuple(w.shape[0] for w in policy.weights[:-1])
    old, new = get_layout(policy.layout), get_layout(cfg.env.observation)
    if not new.extends(old):
        raise ConfigError(
            f"{path}: layout {policy.layout}, the config's env.observation {cfg.env.observation} does not extend it"
        )
    arch = tuple(cfg.ppo.net_arch)
    narrower = len(hidden) != len(arch) or any(a < h for a, h in zip(arch, hidden, strict=True))
    if narrower or policy.activation != cfg.ppo.activation:
        raise ConfigError(
            f"{path}: a {policy.activation} network {list(hidden)}, the config's ppo is "
            f"{cfg.ppo.activation} {list(arch)} (as many layers, none narrower)"
        )
    if policy.base != cfg.env.base:
        raise ConfigError(
            f"{path}: its actions are added to the base law {policy.base}, the config's env.base is {cfg.env.base}"
        )
    if policy.horizontal != "policy" and cfg.env.horizontal == "policy":
        raise ConfigError(
            f"{path}: its N and E are flown by {policy.horizontal}, untrained in the network; "
            f"the config's env.horizontal is policy"
        )
    if policy.descent != "none":
        print(
            f"{path}: its descent law {policy.descent} is flown, not trained: the export has none "
            "(python -m training.descent sets it)"
        )
    vec = _new_normalisation(venv, cfg.ppo)
    if not vec.norm_obs or (policy.obs_clip, policy.obs_eps) != (float(vec.clip_obs), float(vec.epsilon)):
        raise ConfigError(f"{path}: its observation clip and epsilon differ from the config's ppo normalisation")
    rms = vec.obs_rms
    # the file's trim folded into the mean: the model acts as the file does; its export has no trim of its own
    rms.mean[: old.size], rms.var[: old.size], rms.count = policy.obs_centre, policy.obs_var, POLICY_FILE_RMS_COUNT
    if policy.trim_rel_pos_m != NO_TRIM:
        print(f"{path}: its trim {list(policy.trim_rel_pos_m)} m is folded into the observation normalisation")
    if new.size > old.size:
        print(f"widening {path}: {old.size} -> {new.size} inputs")
        rms.mean[old.size :], rms.var[old.size :] = _new_inputs_stats(venv, policy.act, old.size, cfg.env.max_steps)
        venv.seed(cfg.run.seed)
    model = _new_model(vec, cfg, out)
    if arch != hidden:
        print(f"widening {path}: hidden layers {list(hidden)} -> {list(arch)}")
    with torch.no_grad():
        for lin, w, b in zip(_actor_linears(model), policy.weights, policy.biases, strict=True):
            _embed(lin.weight, torch.as_tensor(w))
            lin.bias[: len(b)] = torch.as_tensor(b)
        if policy.log_std is not None:
            model.policy.log_std.copy_(torch.as_tensor(policy.log_std))
            print(f"exploring with the file's log_std {np.round(policy.log_std, 2).tolist()}")
    _critic_warmup(model, cfg)
    return model, vec


def _critic_warmup(model, cfg: TrainConfig) -> None:
    """Let a new critic learn alone, the actor frozen, for ``run.critic_warmup_steps``:
    PPO's first updates with an untrained critic would wreck an actor that already flies."""
    frozen = [param for lin in _actor_linears(model) for param in lin.parameters()] + [model.policy.log_std]
    if cfg.run.critic_warmup_steps > 0:
        for param in frozen:
            param.requires_grad_(False)
        model.learn(total_timesteps=cfg.run.critic_warmup_steps, tb_log_name="critic_warmup")
        for param in frozen:
            param.requires_grad_(True)


def _check_resumed_base(resume: Path, cfg: TrainConfig) -> None:
    """A model resumed from its run folder (``config.yaml`` beside it, or above its
    ``checkpoints/``) must add its actions to the config's base law: its actions are a
    residual on that law, or on none."""
    for folder in (resume.parent, resume.parent.parent):
        saved = folder / "config.yaml"
        if saved.exists():
            base = (yaml.safe_load(saved.read_text()) or {}).get("env", {}).get("base", "none")
            if base != cfg.env.base:
                raise ConfigError(
                    f"{resume}: trained on the base law {base} ({saved}), the config's env.base is {cfg.env.base}"
                )
            return


def start_on_base(model, cfg: TrainConfig) -> None:
    """A fresh actor on a base law (``env.base``) starts as the law alone: its action mean's
    last layer is zeroed, so every residual is nil, and the critic learns the law's values
    alone first (``_critic_warmup``)."""
    import torch

    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    print(
        f"on the base law {cfg.env.base}: a nil residual; the critic learns {cfg.run.critic_warmup_steps:,} steps alone"
    )
    _critic_warmup(model, cfg)


WARM_START_BATCH = 4096
WARM_START_LR = 1e-3


def warm_start(model, vec, cfg: TrainConfig) -> dict[str, Any]:
    """Behaviour cloning: fit a fresh actor's mean action to a guidance law's commands
    (``run.warm_start``, e.g. ``pid-rel``) on ``run.warm_start_steps`` env steps of the
    law flying the training env, then let the critic learn alone (``_critic_warmup``).

    From a random actor PPO on the landing task tends to settle into hovering: crashes
    cost at once, a hover that times out costs little the critic can see (FINDINGS.md,
    docs/training_log.md). An actor that already lands, however roughly, starts PPO on
    the far side of that trap. The law's flying also seeds the observation normalisation.
    Returns what was done: the law, the steps, the fit's first and last loss."""
    import torch

    from companion.guidance import make_guidance
    from companion.observation import accel_to_action

    run = cfg.run
    core = vec.venv.core
    law = make_guidance(run.warm_start, core.n)
    vec.reset()
    law.reset(slice(None))
    raw, target = [], []
    for _ in range(max(run.warm_start_steps // core.n, 1)):
        action = accel_to_action(law.accel(core.seen(), cfg.env.dt_s)).astype(np.float32)
        raw.append(vec.get_original_obs().copy())
        target.append(action)
        _, _, done, _ = vec.step(action)
        law.reset(np.flatnonzero(done))
    x = torch.as_tensor(vec.normalize_obs(np.concatenate(raw)), dtype=torch.float32)
    y = torch.as_tensor(np.concatenate(target))
    params = [param for lin in _actor_linears(model) for param in lin.parameters()]
    optimiser = torch.optim.Adam(params, lr=WARM_START_LR)
    order = torch.Generator().manual_seed(run.seed)
    losses = []
    for _ in range(run.warm_start_epochs):
        total = 0.0
        for batch in torch.randperm(len(x), generator=order).split(WARM_START_BATCH):
            mean = model.policy.get_distribution(x[batch]).distribution.mean
            loss = ((mean - y[batch]) ** 2).mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(batch)
        losses.append(total / len(x))
    print(f"warm start: imitates {run.warm_start} on {len(x):,} steps, loss {losses[0]:.4f} -> {losses[-1]:.4f}")
    _critic_warmup(model, cfg)
    return {"law": run.warm_start, "env_steps": len(x), "loss_first": losses[0], "loss_last": losses[-1]}


def _embed(new, old) -> None:
    """Put a smaller layer's weight ``old`` ``(out, in)`` into ``new`` in place, so that
    its first ``out`` units compute exactly what they did: they get zero weight from the
    new inputs (a longer layout's, or a widened layer's new units). Rows past ``out`` (a
    widened layer's new units) keep their fresh initialisation, so they compute
    something and can learn, and the next layer gives them zero weight in turn: the
    network's output is unchanged."""
    out_units, in_units = old.shape
    new[:out_units] = 0.0
    new[:out_units, :in_units] = old


WIDEN_SAMPLE_STEPS = 50  # env steps (times n_envs) that measure the new inputs' normalisation


def _new_inputs_stats(venv, act, old_size: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of the inputs past ``old_size`` over ``steps`` steps of ``venv``
    flown by ``act`` (the old policy: raw observations cut to its inputs -> actions)."""
    sample = [venv.reset()]
    for _ in range(steps):
        venv.step_async(act(sample[-1][:, :old_size]))
        sample.append(venv.step_wait()[0])
    added = np.concatenate(sample)[:, old_size:]
    return added.mean(axis=0), added.var(axis=0)


def widen(old_model, old_vec, venv, cfg: TrainConfig, out: Path):
    """A fresh model and normalisation for ``venv`` (a longer observation than the old
    model's) that act exactly as the old ones: the old weights, zero on the new inputs.

    The new inputs' mean and variance are measured over ``WIDEN_SAMPLE_STEPS`` steps of
    the env flown by the old policy (as training will fly it: sampled actions); the old
    inputs keep their statistics."""
    old_size = old_model.observation_space.shape[0]
    new_size = venv.observation_space.shape[0]
    layout = get_layout(cfg.env.observation)
    if not any(layout.extends(lay) for lay in LAYOUTS.values() if lay.size == old_size):
        raise ConfigError(f"cannot widen a model of {old_size} inputs to {layout.name}: it does not extend theirs")
    vec = _new_normalisation(venv, cfg.ppo)
    model = _new_model(vec, cfg, out)
    state = model.policy.state_dict()
    for key, old in old_model.policy.state_dict().items():
        new = state[key]
        if new.shape == old.shape:
            new.copy_(old)
        elif new.ndim == 2 and new.shape[0] == old.shape[0] and new.shape[1] == new_size and old.shape[1] == old_size:
            _embed(new, old)  # an input layer: the new inputs start unused
        else:
            raise ConfigError(f"cannot widen {key}: {tuple(old.shape)} -> {tuple(new.shape)} (another network?)")
    model.policy.load_state_dict(state)

    def act(obs: np.ndarray) -> np.ndarray:
        return old_model.predict(old_vec.normalize_obs(obs), deterministic=False)[0]

    rms = vec.obs_rms
    rms.mean[:old_size], rms.var[:old_size] = old_vec.obs_rms.mean, old_vec.obs_rms.var
    rms.mean[old_size:], rms.var[old_size:] = _new_inputs_stats(venv, act, old_size, WIDEN_SAMPLE_STEPS)
    rms.count = old_vec.obs_rms.count
    vec.ret_rms = old_vec.ret_rms
    model.num_timesteps = old_model.num_timesteps
    return model, vec


def run(
    cfg: TrainConfig, out: Path, resume: Path | None = None, progress_bar: bool = True, command: str = ""
) -> dict[str, Any]:
    """Train, checkpoint, export and evaluate; returns the run summary (also in ``out``)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback

    from training.evaluate import format_summary

    if cfg.run.warm_start is not None and resume is not None:
        raise ConfigError(f"run.warm_start ({cfg.run.warm_start}) starts a fresh actor; it cannot resume {resume}")
    torch.set_num_threads(cfg.run.torch_threads)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    write_text_atomic(out / "command.txt", command + "\n")

    ppo = cfg.ppo
    venv = make_vec_env(ppo.n_envs, **asdict(cfg.env))
    venv.seed(cfg.run.seed)
    t0 = time.perf_counter()
    start_steps = 0  # a policy file's critic warm-up is part of this run's cost
    on_base = False  # a fresh actor on a base law: its critic warm-up counts too
    if resume is not None and resume.suffix == ".npz":
        print(f"from the policy file {resume}: a new critic learns {cfg.run.critic_warmup_steps:,} steps alone")
        model, vec = from_policy_file(resume, venv, cfg, out)
    elif resume is not None:
        _check_resumed_base(resume, cfg)
        with normalisation_stats(resume).open("rb") as f:
            old_vec = pickle.load(f)  # VecNormalize.load's first half; set_venv (which checks the shape) is its second
        old_size, new_size = old_vec.observation_space.shape[0], venv.observation_space.shape[0]
        if old_size == new_size:
            old_vec.set_venv(venv)
            vec = old_vec
            model = PPO.load(str(resume), env=vec, device="cpu")
            start_steps = model.num_timesteps
        else:
            print(f"widening {resume}: {old_size} -> {new_size} inputs")
            model, vec = widen(PPO.load(str(resume), device="cpu"), old_vec, venv, cfg, out)
            venv.seed(cfg.run.seed)
    else:
        vec = _new_normalisation(venv, ppo)
        model = _new_model(vec, cfg, out)
        if on_base := cfg.env.base != "none" and cfg.run.warm_start is None:
            start_on_base(model, cfg)
    warm = warm_start(model, vec, cfg) if cfg.run.warm_start is not None else None
    callbacks = []
    if cfg.run.checkpoint_every:
        callbacks.append(
            CheckpointCallback(
                save_freq=max(cfg.run.checkpoint_every // ppo.n_envs, 1),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
                save_vecnormalize=True,
            )
        )
    model.learn(
        total_timesteps=cfg.run.total_timesteps,
        callback=callbacks,
        progress_bar=progress_bar,
        reset_num_timesteps=resume is None and warm is None and not on_base,  # a warm start's critic steps count
        tb_log_name="ppo",
    )
    for i, stage in enumerate(cfg.run.stages):
        venv.core.cfg = stage_env(cfg.env, stage)
        print(f"stage {i + 2}: {stage.timesteps:,} more steps, reward {stage.reward}, env {stage.env}", flush=True)
        model.learn(
            total_timesteps=stage.timesteps,
            callback=callbacks,
            progress_bar=progress_bar,
            reset_num_timesteps=False,
            tb_log_name="ppo",
        )
    wall_s = time.perf_counter() - t0
    steps = model.num_timesteps - start_steps
    model.save(str(out / "model.zip"))
    vec.save(str(out / "vecnormalize.pkl"))
    policy = export_policy(model, vec, cfg, out / "policy.npz")
    trim = None
    if cfg.run.trim_episodes:
        from companion.policy import save_policy
        from training.trim import measure_trim

        try:
            trim, _ = measure_trim(policy, cfg.run.trim_episodes)
        except ValueError as exc:  # no touchdown to measure on, or a pd-v1 horizontal: nothing to trim
            print(f"not trimmed: {exc}")
        else:
            save_policy(out / "policy.npz", replace(policy, trim_rel_pos_m=trim))
            print(f"trimmed the export by N {trim[0]:+.4f} E {trim[1]:+.4f} m (training.trim)")
    evaluations = evaluate_policy_file(out / "policy.npz", cfg)
    summary = {
        "steps": int(model.num_timesteps),
        "steps_this_run": int(steps),
        "wall_s": wall_s,
        "steps_per_s": steps / wall_s if wall_s > 0 else None,
        "config_digest": cfg.digest(),
        "warm_start": warm,  # the imitation's own env steps are not in steps_this_run
        "trim_rel_pos_m": trim,
        "evaluations": evaluations,
    }
    write_json_atomic(out / "eval.json", summary)
    print(f"trained {steps:,} steps in {wall_s:.0f} s ({summary['steps_per_s']:,.0f} steps/s) -> {out}")
    for s in evaluations:
        print(format_summary(s))
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vsqp-train", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--config", type=Path, required=True, help="YAML with env, ppo, run blocks, or a chain of such files"
    )
    parser.add_argument("--out", type=Path, help="run directory (default runs/<config name>)")
    parser.add_argument("--resume", type=Path, help="checkpoint model zip, or a policy file (.npz), to continue from")
    parser.add_argument(
        "--total-timesteps",
        type=int,
        help="override run.total_timesteps: the first stage's steps (run.stages and a warm start come on top)",
    )
    parser.add_argument("--seed", type=int, help="override run.seed")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    command = shlex.join(["vsqp-train", *(argv if argv is not None else sys.argv[1:])])
    from training.chain import is_chain_file

    if is_chain_file(args.config):
        return _main_chain(args, command)
    try:
        cfg = load_train_config(args.config)
        overrides = {k: v for k, v in (("total_timesteps", args.total_timesteps), ("seed", args.seed)) if v is not None}
        if overrides:
            cfg = replace(cfg, run=replace(cfg.run, **overrides))
        if args.total_timesteps is not None and cfg.run.stages:
            more = sum(stage.timesteps for stage in cfg.run.stages)
            print(f"vsqp-train: --total-timesteps is the first stage's; run.stages add {more:,} more steps")
    except ConfigError as exc:
        print(f"vsqp-train: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / args.config.stem
    if args.resume is not None and args.resume.suffix != ".npz":
        try:
            normalisation_stats(args.resume)
        except ConfigError as exc:
            print(f"vsqp-train: {exc}", file=sys.stderr)
            return 2
    try:
        run(cfg, out, resume=args.resume, progress_bar=not args.no_progress, command=command)
    except ConfigError as exc:
        print(f"vsqp-train: {exc}", file=sys.stderr)
        return 2
    return 0


def _main_chain(args: argparse.Namespace, command: str) -> int:
    """``--config`` names a chain (:mod:`training.chain`): its stages in one run."""
    from training.chain import load_chain, run_chain

    one_config = (("--resume", args.resume), ("--total-timesteps", args.total_timesteps))
    refused = [flag for flag, value in one_config if value is not None]
    if refused:
        print(f"vsqp-train: {args.config} is a chain: {', '.join(refused)} applies to one config", file=sys.stderr)
        return 2
    try:
        chain = load_chain(args.config, seed=args.seed)
        out = args.out or Path("runs") / args.config.name.removesuffix(".yaml").removesuffix(".chain")
        run_chain(chain, out, not args.no_progress, command, seed=args.seed)
    except ConfigError as exc:
        print(f"vsqp-train: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
