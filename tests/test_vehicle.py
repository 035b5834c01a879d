import numpy as np
import pytest
from scipy import signal

from sitl.vehicle import (
    ACC,
    EQ1_DEN,
    EQ1_NUM,
    ORDER4_DEN,
    POS,
    VEL,
    VehicleBatch,
    continuous_state_space,
    discretise,
    simulate,
    transfer_function,
)

T_15 = np.linspace(0.0, 15.0, 1501)


def step_response(num, den, t=T_15):
    return signal.step((num, den), T=t)[1]


def test_fourth_order_step_matches_eq1_within_0_005():
    y6 = step_response(EQ1_NUM, EQ1_DEN)
    y4 = step_response(*transfer_function(4))
    assert np.max(np.abs(y6 - y4)) < 0.005


def test_fourth_order_is_design_md_reduction():
    num, den = transfer_function(4)
    np.testing.assert_allclose(den, ORDER4_DEN)
    np.testing.assert_allclose(num, [206.0, 793.0], rtol=1.1e-3)  # DESIGN.md's rounded numerator


@pytest.mark.parametrize("order", [4, 6])
def test_dc_gain_is_one(order):
    num, den = transfer_function(order)
    assert np.polyval(num, 0.0) / np.polyval(den, 0.0) == pytest.approx(1.0, abs=1e-12)
    x = simulate(order, 0.1, np.ones(600))  # 60 s of a unit command
    assert x[-1, ACC] == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("order", [4, 6])
@pytest.mark.parametrize("dt_s", [0.1, 0.01])
def test_discrete_matches_continuous_step(order, dt_s):
    k = int(round(15.0 / dt_s))
    x = simulate(order, dt_s, np.ones(k))
    t = np.arange(k + 1) * dt_s
    y = step_response(*transfer_function(order), t=t)
    # ZOH is exact for a held step: the samples agree to integration accuracy.
    np.testing.assert_allclose(x[:, ACC], y, atol=1e-6)


@pytest.mark.parametrize("order", [4, 6])
def test_position_and_velocity_integrate_acceleration(order):
    a, b = continuous_state_space(order)
    c = np.zeros((3, a.shape[0]))
    c[0, POS] = c[1, VEL] = c[2, ACC] = 1.0
    t = np.linspace(0, 10, 2001)
    _, y, _ = signal.lsim((a, b, c, np.zeros((3, 1))), np.ones_like(t), t)
    vel_from_acc = np.concatenate([[0], np.cumsum(0.5 * (y[1:, 2] + y[:-1, 2]) * np.diff(t))])
    np.testing.assert_allclose(y[:, 1], vel_from_acc, atol=2e-4)
    x = simulate(order, 0.01, np.ones(1000))
    np.testing.assert_allclose(x[:, POS], y[::2, 0][: len(x)], atol=1e-6)


def test_state_count_is_18_for_fourth_order():
    v = VehicleBatch(5, order=4)
    assert v.state.shape == (6, 5, 3)
    assert v.state[:, 0].size == 18


def test_batched_equals_looped():
    rng = np.random.default_rng(0)
    n, steps = 7, 50
    u = rng.uniform(-2, 2, (steps, n, 3))
    gain = rng.uniform(0.8, 1.2, n)
    batch = VehicleBatch(n, order=6, dt_s=0.05)
    batch.set_state(slice(None), rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))
    start = batch.state.copy()
    for k in range(steps):
        batch.step(u[k], input_gain=gain)
    model = discretise(6, 0.05)
    for i in range(n):
        for axis in range(3):
            x = start[:, i, axis]
            for k in range(steps):
                x = model.ad @ x + model.bd * u[k, i, axis] * gain[i]
            np.testing.assert_allclose(batch.state[:, i, axis], x, rtol=1e-12, atol=1e-12)


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="order"):
        transfer_function(5)
    with pytest.raises(ValueError, match="dt_s"):
        discretise(4, 0.0)
