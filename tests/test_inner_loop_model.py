"""The companion's inner-loop model: the measured acceleration carried from its sample's
instant to the guidance step's, against the SITL's vehicle model flying the same targets."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.app import Companion, CompanionConfig, imu_stamp
from companion.cli import load_config
from companion.estimator import GRAVITY_M_S2, InnerLoopModel, VehicleEstimator
from companion.guidance import PidRel
from sitl.vehicle import VehicleBatch
from tests.test_companion import Outbox

DT = InnerLoopModel.DT_S


def flown(commands: np.ndarray, hold_steps: int) -> np.ndarray:
    """The acceleration the SITL's model flies, at every DT, each command held hold_steps."""
    v = VehicleBatch(1, order=4, dt_s=DT)
    out = [v.accel_ned_m_s2[0].copy()]
    for u in commands:
        for _ in range(hold_steps):
            v.step(u[None])
            out.append(v.accel_ned_m_s2[0].copy())
    return np.array(out)


def level_sample(est: VehicleEstimator, t_s: float, acc: np.ndarray, attitude_t_s: float | None = None) -> None:
    """An IMU sample of a level vehicle: the specific force is the acceleration less gravity."""
    est.on_attitude(0.0, 0.0, 0.0, t_s if attitude_t_s is None else attitude_t_s)
    assert est.on_specific_force(t_s, tuple(np.asarray(acc) - [0.0, 0.0, GRAVITY_M_S2]))


def test_a_stale_sample_is_carried_to_the_instant_asked_for():
    """Targets changing every 0.1 s from rest; each step asks for the acceleration now,
    with the newest IMU sample 60 ms old. Carried by the model it is the flown
    acceleration; the sample itself is far off."""
    rng = np.random.default_rng(3)
    commands = rng.uniform(-2, 2, size=(30, 3))
    hold = 20  # 0.1 s of DT steps
    truth = flown(np.vstack([np.zeros((1, 3)), commands]), hold)  # 0.1 s at rest, then the targets
    model = InnerLoopModel()
    est = VehicleEstimator(model)
    model.command(0.0, np.zeros(3))
    for k, u in enumerate(commands):
        model.command(0.1 * (k + 1), u)
    carried, raw = [], []
    lag = 12  # 60 ms
    for i in range(200, len(truth), 20):  # 1 s in, past the warm-up
        level_sample(est, (i - lag) * DT, truth[i - lag])
        carried.append(est.acceleration(i * DT) - truth[i])
        raw.append(truth[i - lag] - truth[i])
    assert np.max(np.abs(carried)) < 1e-6
    assert np.max(np.abs(raw)) > 0.2  # the test would see an uncarried sample


def test_the_horizontal_acceleration_is_carried_from_the_attitudes_instant():
    """Level or tilted, hover's horizontal acceleration is gravity over the tilt: it is as
    old as the attitude it was rotated with, the vertical as old as the IMU sample."""
    model = InnerLoopModel()
    est = VehicleEstimator(model)
    model.command(0.0, np.zeros(3))
    model.command(1.0, np.array([1.0, -1.0, 0.5]))
    level_sample(est, 1.05, np.zeros(3), attitude_t_s=1.02)
    assert est.acc_from_s.tolist() == pytest.approx([1.02, 1.02, 1.05])
    m = model.change(est.acc_from_s, 1.1)
    assert m is not None
    assert m[0] == pytest.approx(model.output(1.1)[0] - model.output(1.02)[0])
    assert m[2] == pytest.approx(model.output(1.1)[2] - model.output(1.05)[2])
    # an attitude from another time is not the sample's pair: both read the sample's instant
    level_sample(est, 1.5, np.zeros(3), attitude_t_s=0.5)
    assert est.acc_from_s.tolist() == pytest.approx([1.5, 1.5, 1.5])


def test_no_carry_until_the_model_has_run_nor_after_a_reset():
    model = InnerLoopModel()
    est = VehicleEstimator(model)
    measured = np.array([0.3, -0.2, 0.1])
    level_sample(est, 0.2, measured)
    assert np.allclose(est.acceleration(0.3), measured)  # no target sent yet
    model.command(0.0, np.zeros(3))
    model.command(0.1, np.array([2.0, 2.0, 2.0]))
    assert np.allclose(est.acceleration(0.3), measured)  # sample within the warm-up
    level_sample(est, 0.6, measured)
    assert not np.allclose(est.acceleration(0.7), measured)
    model.reset()  # e.g. a velocity target: the model no longer knows what is flown
    assert np.allclose(est.acceleration(0.7), measured)


def test_bad_targets_are_ignored_and_a_long_gap_starts_afresh():
    model = InnerLoopModel()
    model.command(math.nan, np.ones(3))
    model.command(0.0, np.array([math.inf, 0.0, 0.0]))
    assert model.x is None
    model.command(0.0, np.ones(3))
    model.advance(0.5)
    assert model.output(0.5) == pytest.approx(np.ones(3))  # started in the held target's steady state
    model.advance(0.6 + InnerLoopModel.MAX_GAP_S)  # not asked for longer than a landing would
    assert model.x is None and model.change(np.full(3, 3.0), 3.1) is None


def test_targets_sent_drive_the_model_and_a_velocity_target_resets_it():
    out = Outbox()
    comp = Companion(CompanionConfig(guidance="pid-rel", accel_model=True), PidRel(1), out)
    comp.mode, comp.armed = 4, True  # GUIDED (Copter), armed
    assert comp.guided_armed()
    comp._send(np.array([0.5, 0.0, -0.2]), 10.0)
    assert comp.vehicle.model.x is not None and out.setpoints
    comp._send_velocity(np.zeros(3), 10.1)
    assert comp.vehicle.model.x is None
    off = Companion(CompanionConfig(guidance="pid-rel"), PidRel(1), Outbox())  # the default
    assert off.vehicle.model is None
    assert comp.summary()["accel_model"] is True and off.summary()["accel_model"] is False


def test_the_accel_model_option_reaches_the_config():
    assert load_config(None, {"accel_model": True}).accel_model is True
    assert load_config(None, {}).accel_model is False


@pytest.mark.parametrize(
    ("time_usec", "arrival", "expected"),
    [
        (9_950_000, 10.0, 9.95),  # since boot, 50 ms before its arrival
        (10_010_000, 10.0, 10.0),  # a little after: the clock's lag, the arrival
        (1_797_000_000_000_000, 10.0, 10.0),  # Unix time: another epoch, the arrival
        (5_000_000, 10.0, 10.0),  # seconds old: not this sample's instant
    ],
)
def test_an_imu_sample_is_stamped_with_its_own_instant_when_plausible(time_usec, arrival, expected):
    assert imu_stamp(time_usec, arrival) == pytest.approx(expected)


_value = st.one_of(st.floats(-3.0, 3.0), st.sampled_from([math.nan, math.inf, -math.inf, 1e300]))


@settings(max_examples=60, deadline=None)
@given(
    steps=st.lists(st.tuples(st.floats(0.0, 0.4), st.tuples(_value, _value, _value)), min_size=1, max_size=40),
    ask=st.lists(st.tuples(st.floats(0.0, 1.5), st.floats(0.0, 1.5)), min_size=1, max_size=10),
)
def test_whatever_the_targets_a_carry_is_finite_and_bounded_or_none(steps, ask):
    """Targets at any spacing, some garbage: every change the model offers is finite and
    within its bound, or it offers none; a held target changes nothing."""
    model = InnerLoopModel()
    t = 0.0
    for dt, u in steps:
        t += dt
        model.command(t, np.array(u))
    for back, ahead in ask:
        delta = model.change(np.full(3, t - back), t + ahead)
        assert delta is None or (np.all(np.isfinite(delta)) and np.max(np.abs(delta)) <= model.MAX_CHANGE_M_S2)
    held = InnerLoopModel()
    for k in range(20):
        held.command(0.1 * k, np.array([1.0, -0.5, 2.0]))
    assert np.allclose(held.change(np.full(3, 1.0), 1.9), 0.0, atol=1e-9)
