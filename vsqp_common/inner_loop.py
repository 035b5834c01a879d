"""The ANDI+VSQP inner loop's model: the per-axis transfer function ``a(s) / a_des(s)`` of
the VSQP in hover with its ANDI controller (paper Eq. 1), its 4th-order equivalent, and
their exact zero-order-hold discretisation (scipy). Pure maths, shared: the SITL's vehicle
(``sitl.vehicle``), the training env and the companion's inner-loop model
(``companion.estimator.InnerLoopModel``) use the same, and the companion imports nothing
of the SITL's. The models and the state layout are described in ``sitl.vehicle``.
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
