"""ANDI+VSQP reduced vehicle model: desired acceleration in, position/velocity/acceleration out.

This module owns the per-axis transfer function `a(s) / a_des(s)` of the VSQP in hover
with its ANDI inner controller (paper Eq. 1), its 4th-order equivalent, and their exact
zero-order-hold discretisation. It is pure maths over numpy arrays: no clock, no I/O.

Models
------
========  ===========================================================================
order     transfer function a(s) / a_des(s)
========  ===========================================================================
6         Eq. 1: (206 s^3 + 861.1 s^2 + 287 s + 95.68) /
          (s^6 + 20.22 s^5 + 143.3 s^4 + 682 s^3 + 1021 s^2 + 340.2 s + 95.68)
4         Eq. 1 with the nearly cancelling pair (poles -0.1661+-0.3048j, zeros
          -0.1653+-0.3055j) removed: DESIGN.md's denominator
          (s^4 + 19.89 s^3 + 136.6 s^2 + 634.2 s + 793.8) with the numerator rescaled
          to unit DC gain, (206.21 s + 793.8). DESIGN.md rounds the numerator to
          206 s + 793 (DC gain 0.999); unit gain keeps a held command exact. Both agree
          with Eq. 1's step response within 0.004 over 0-15 s.
========  ===========================================================================

State (per vehicle, per axis, NED)
----------------------------------
``[p, v, a, x_2, ..., x_n]``: position (m), velocity (m/s), achieved acceleration
(m/s^2) and the remaining ``n - 1`` states of the observable canonical realisation of
the transfer function (``x_1`` *is* the acceleration, so ``state[..., ACC]`` is the
measured acceleration). With the 4th-order model that is 6 states per axis, 18 for
three axes, matching the paper's {p, v, a, a', a'', a'''} (Eq. 7).

The batched step keeps the states of N vehicles state-major, ``(n_states, N, 3)``,
takes commands ``(N, 3)`` and advances all of them in one matrix product.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete

# Paper Eq. 1 (6th order), highest power first.
EQ1_NUM = (206.0, 861.1, 287.0, 95.68)
EQ1_DEN = (1.0, 20.22, 143.3, 682.0, 1021.0, 340.2, 95.68)
# The 4th-order equivalent (DESIGN.md), numerator rescaled to unit DC gain.
ORDER4_DEN = (1.0, 19.89, 136.6, 634.2, 793.8)
ORDER4_NUM = (206.0 * 793.8 / 793.0, 793.8)

TRANSFER_FUNCTIONS = {
    4: (ORDER4_NUM, ORDER4_DEN),
    6: (EQ1_NUM, EQ1_DEN),
}

# Named state slots along the last axis.
POS = 0
VEL = 1
ACC = 2
N_AXES = 3


def transfer_function(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (highest power first) of the model of that order."""
    if order not in TRANSFER_FUNCTIONS:
        raise ValueError(f"vehicle model order must be one of {sorted(TRANSFER_FUNCTIONS)}, got {order}")
    num, den = TRANSFER_FUNCTIONS[order]
    return np.asarray(num, dtype=float), np.asarray(den, dtype=float)


def continuous_state_space(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of one axis, state ``[p, v, x_1 .. x_n]`` with ``x_1 = a``.

    Observable canonical form of ``num/den``: ``x_i' = -d_i x_1 + x_{i+1} + b_i u``
    (``d_i``, ``b_i`` the monic denominator and the zero-padded numerator coefficients
    below the leading power), output ``a = x_1``; then ``p' = v``, ``v' = a``.
    """
    num, den = transfer_function(order)
    num = num / den[0]
    den = den / den[0]
    n = len(den) - 1
    b = np.zeros(n)
    b[n - len(num) :] = num  # strictly proper: numerator shorter than denominator
    a_tf = np.zeros((n, n))
    a_tf[:, 0] = -den[1:]
    a_tf[:-1, 1:] = np.eye(n - 1)

    a = np.zeros((n + 2, n + 2))
    a[POS, VEL] = 1.0
    a[VEL, ACC] = 1.0
    a[ACC:, ACC:] = a_tf
    bvec = np.zeros((n + 2, 1))
    bvec[ACC:, 0] = b
    return a, bvec


@dataclass(frozen=True)
class DiscreteModel:
    """Exact ZOH discretisation of one axis; the same matrices serve every axis.

    ``ad`` is ``(n_states, n_states)``, ``bd`` is ``(n_states,)``.
    """

    order: int
    dt_s: float
    ad: np.ndarray
    bd: np.ndarray

    @property
    def n_states(self) -> int:
        return self.ad.shape[0]


def discretise(order: int, dt_s: float) -> DiscreteModel:
    """Zero-order-hold discretisation (scipy) of the model at time step ``dt_s``."""
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s must be a positive finite number, got {dt_s}")
    a, b = continuous_state_space(order)
    c = np.zeros((1, a.shape[0]))
    d = np.zeros((1, 1))
    ad, bd, *_ = cont2discrete((a, b, c, d), dt_s, method="zoh")
    return DiscreteModel(order=order, dt_s=float(dt_s), ad=np.ascontiguousarray(ad), bd=bd[:, 0].copy())


class VehicleBatch:
    """N vehicles stepped together under held desired accelerations.

    ``state`` is state-major, ``(n_states, N, 3)``: ``state[POS]``, ``state[VEL]`` and
    ``state[ACC]`` are the ``(N, 3)`` NED position, velocity and acceleration, the rest
    the model's internal states. ``step`` applies ``accel_des_ned_m_s2`` ``(N, 3)`` for
    ``dt_s`` as one ``Ad @ X + Bd u`` over all vehicles and axes, optionally scaled per
    vehicle by ``input_gain`` (a model-perturbation hook).
    """

    def __init__(self, n: int, order: int = 4, dt_s: float = 0.1):
        self.model = discretise(order, dt_s)
        self.n = int(n)
        self.state = np.zeros((self.model.n_states, self.n, N_AXES))

    @property
    def pos_ned_m(self) -> np.ndarray:
        return self.state[POS]

    @property
    def vel_ned_m_s(self) -> np.ndarray:
        return self.state[VEL]

    @property
    def accel_ned_m_s2(self) -> np.ndarray:
        return self.state[ACC]

    def set_state(
        self,
        index: np.ndarray | slice,
        pos_ned_m: np.ndarray,
        vel_ned_m_s: np.ndarray,
        accel_ned_m_s2: np.ndarray,
    ) -> None:
        """Place vehicles ``index`` at the given p, v, a with the higher states zero."""
        block = np.zeros((self.model.n_states,) + np.shape(pos_ned_m))
        block[POS] = pos_ned_m
        block[VEL] = vel_ned_m_s
        block[ACC] = accel_ned_m_s2
        self.state[:, index] = block

    def step(self, accel_des_ned_m_s2: np.ndarray, input_gain: np.ndarray | None = None) -> None:
        u = accel_des_ned_m_s2 if input_gain is None else accel_des_ned_m_s2 * input_gain[:, None]
        self.state = step_states(self.state, u, self.model.ad, self.model.bd)


def step_states(state: np.ndarray, u: np.ndarray, ad: np.ndarray, bd: np.ndarray) -> np.ndarray:
    """Pure batched step of state-major ``state`` ``(n, ...)`` under ``u`` ``(...)``:
    ``Ad @ state + Bd u``, one matrix product over every vehicle and axis."""
    flat = state.reshape(state.shape[0], -1)
    out = ad @ flat
    out += np.multiply.outer(bd, np.ravel(u))
    return out.reshape(state.shape)


def simulate(order: int, dt_s: float, accel_des: np.ndarray) -> np.ndarray:
    """Single-axis acceleration response to a command sequence, starting at rest.

    ``accel_des`` is ``(K,)`` held for ``dt_s`` each; returns the state ``(K + 1, n)``.
    """
    model = discretise(order, dt_s)
    x = np.zeros(model.n_states)
    out = [x]
    for u in np.asarray(accel_des, dtype=float):
        x = model.ad @ x + model.bd * u
        out.append(x)
    return np.array(out)
