"""ANDI+VSQP reduced vehicle model: desired acceleration in, position/velocity/acceleration out.

This module describes the per-axis transfer function `a(s) / a_des(s)` of the VSQP in hover
with its ANDI inner controller (paper Eq. 1), its 4th-order equivalent, and their exact
zero-order-hold discretisation (their maths in ``vsqp_common.inner_loop``, which the
companion shares), and steps vehicles with them. Pure maths over numpy arrays: no clock, no I/O.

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

import numpy as np

# The model itself is shared with the env and the companion (vsqp_common.inner_loop).
from vsqp_common.inner_loop import (  # noqa: F401 (re-exported: sitl.vehicle's API)
    ACC,
    EQ1_DEN,
    EQ1_NUM,
    N_AXES,
    ORDER4_DEN,
    ORDER4_NUM,
    POS,
    TRANSFER_FUNCTIONS,
    VEL,
    DiscreteModel,
    continuous_state_space,
    discretise,
    transfer_function,
)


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
