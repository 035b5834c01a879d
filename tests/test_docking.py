"""The deck dock (``descent: ...wave-dock-v1``, ``companion.docking``): the wave forecast,
the planner, the predictability gate, the handover, the chain of descent laws, and the
dock flown on the shipped network."""

from dataclasses import replace
from functools import partial

import numpy as np
import pytest

from companion.docking import (
    HORIZON,
    STEP_S,
    WaveDock,
    WaveDockV2,
    WaveDockV3,
    WaveDockV4,
    WaveDockV5,
    ar_ahead,
    ar_fit,
    ar_forecast_error,
    ar_run,
    box_qp,
    dock_planner,
)
from companion.guidance import DescentChain, Kinematics, PpoGuidance, make_descent
from companion.observation import DESCENT_LAWS, HEAVE_LAGS_S, accel_to_action
from companion.policy import SHIPPED_POLICY, load_policy
from training.env import LandingCore
from training.evaluate import run_episodes, scenario_config, summarise
from vsqp_common.crest_fit import MEMORY_S, SCHEDULES, CrestTracker, fit_wave, wave_ahead
from vsqp_common.inner_loop import discretise

D = 2


def _paper_like(t: np.ndarray, walk_seed: int | None = 0) -> np.ndarray:
    """A two-harmonic deck (0.2 Hz, 0.8 m) with the paper's random walk (0.01 m a step)."""
    up = 0.8 * np.sin(1.26 * t + 0.3) + 0.16 * np.sin(2.52 * t + 1.1)
    if walk_seed is not None:
        up = up + np.cumsum(np.random.default_rng(walk_seed).normal(scale=0.01, size=len(t)))
    return up


def _kin(vehicle_up: np.ndarray, pad_up: np.ndarray, vehicle_vel_up=None) -> Kinematics:
    n = len(vehicle_up)
    z = np.zeros((n, 3))
    veh, pad, vel = z.copy(), z.copy(), z.copy()
    veh[:, D], pad[:, D] = -vehicle_up, -pad_up
    if vehicle_vel_up is not None:
        vel[:, D] = -np.asarray(vehicle_vel_up)
    return Kinematics(veh, vel, z.copy(), pad, z.copy(), z.copy(), np.zeros((n, len(HEAVE_LAGS_S))))


def test_the_wave_forecast_of_a_two_harmonic_deck_is_its_future():
    t = np.arange(200) * STEP_S
    up = _paper_like(t, walk_seed=None)
    omega, coef, rms = fit_wave(up[::-1, None], STEP_S)  # newest first
    assert rms[0] < 1e-3 and abs(omega[0] - 1.26) < 5e-3
    ahead = np.linspace(0.0, 3.0, 31)
    rise, vel, acc = wave_ahead(omega, coef, ahead)
    future = t[-1] + ahead
    np.testing.assert_allclose(rise[:, 0], _paper_like(future, None) - up[-1], atol=5e-3)
    want_vel = 0.8 * 1.26 * np.cos(1.26 * future + 0.3) + 0.16 * 2.52 * np.cos(2.52 * future + 1.1)
    want_acc = -0.8 * 1.26**2 * np.sin(1.26 * future + 0.3) - 0.16 * 2.52**2 * np.sin(2.52 * future + 1.1)
    np.testing.assert_allclose(vel[:, 0], want_vel, atol=1e-2)
    np.testing.assert_allclose(acc[:, 0], want_acc, atol=2e-2)


def test_the_bounded_plan_is_the_least_squares_one_inside_its_bounds_and_within_them_outside():
    rng = np.random.default_rng(1)
    p = dock_planner()
    resid = rng.normal(scale=0.05, size=(2 * HORIZON, 3))
    free = p.gain @ resid
    wide = np.full_like(free, 100.0)
    np.testing.assert_allclose(box_qp(p.hessian, p.stack.T @ resid, -wide, wide, free), free, atol=1e-9)
    big = resid * 200.0
    lo, hi = np.full_like(free, -2.5), np.full_like(free, 2.5)
    x = box_qp(p.hessian, p.stack.T @ big, lo, hi, p.gain @ big, iters=300)
    assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
    cost = lambda u: 0.5 * u @ p.hessian @ u - (p.stack.T @ big[:, 0]) @ u  # noqa: E731
    clipped = np.clip(p.gain @ big, lo, hi)[:, 0]
    assert cost(x[:, 0]) <= cost(clipped) + 1e-9  # no worse than clipping the free solution


def test_the_planner_flown_on_its_model_closes_on_a_moving_reference_without_lag():
    """Receding horizon on the inner-loop model: a reference moving as a fast deck (1 m/s
    peak) is tracked within a few centimetres once the start transient is gone, where the
    model's 0.4 s response alone lags it by decimetres."""
    p, m = dock_planner(), discretise(4, STEP_S)
    x = np.zeros((m.n_states, 1))
    j = np.arange(1, HORIZON + 1) * STEP_S
    errs = []
    for step in range(100):
        t = step * STEP_S
        ref = lambda s: 0.8 * np.sin(1.26 * s)  # noqa: E731
        p_ref = ref(t + j)[:, None]
        v_ref = (0.8 * 1.26 * np.cos(1.26 * (t + j)))[:, None]
        a_nom = (-0.8 * 1.26**2 * np.sin(1.26 * (t + j - 0.5 * STEP_S)))[:, None]
        resid = np.vstack(
            [
                p_ref - (p.free_p @ x + p.forced_p @ a_nom),
                np.sqrt(p.w_v) * (v_ref - (p.free_v @ x + p.forced_v @ a_nom)),
            ]
        )
        u = a_nom[0] + box_qp(p.hessian, p.stack.T @ resid, -2.5 - a_nom, 2.5 - a_nom, p.gain @ resid)[0]
        assert abs(u[0]) <= 2.5 + 1e-9
        x = m.ad @ x + m.bd[:, None] * u[None, :]
        errs.append(float(x[0, 0] - ref(t + STEP_S)))
    assert np.max(np.abs(errs[40:])) < 0.03


def _first_predictable(scenario: str, decks: int, make=WaveDock, watch_s: float = 25.0) -> np.ndarray:
    """When (s) the gate of the dock ``make`` first passes each of the scenario's first
    decks (seeds 0...) within ``watch_s`` (inf: never), the vehicle held out of the way."""
    cfg = replace(scenario_config(scenario), start_height_m=30.0, max_episode_s=60.0)
    core = LandingCore(decks, cfg, seeds=list(range(decks)))
    core.reset_envs(np.arange(decks))
    dock, tracker = make(decks), CrestTracker(decks, STEP_S, SCHEDULES["v3"])
    first = np.full(decks, np.inf)
    for step in range(int(round(watch_s / STEP_S))):
        tracker.push(-core.seen().pad_pos_ned_m[:, D])
        verdict = dock.predictable(tracker.buf, np.minimum(tracker.count, len(tracker.buf)))
        assert step >= 99 or not verdict.any()  # nothing before 10 s of deck
        first[verdict & np.isinf(first)] = step * STEP_S
        core.step(accel_to_action(-core.vehicle.vel_ned_m_s))
    return first


def _ever_predictable(scenario: str, decks: int, make=WaveDock) -> np.ndarray:
    return np.isfinite(_first_predictable(scenario, decks, make))


def test_paper_decks_read_predictable_and_sea_state_5_does_not():
    """The gate on the env's own decks (25 s each): 36 of the paper's first 40 and none of
    sea state 5's pass it (sea state 3: 4 of 40, sea state 4: 1)."""
    assert _ever_predictable("paper", 10).sum() >= 8
    assert not _ever_predictable("seastate:5", 20).any()


def test_version_2s_gate_passes_the_paper_decks_sooner_and_its_long_test_keeps_the_seas_out():
    """``wave-dock-v2`` loosens the 2 s test (0.05 m for 5 steps) and adds the 4 s one. On
    40 decks each: the paper's pass a median 13.6 s in (v1 15.1 s), 36 of them within 25 s
    as with v1; sea state 3's 4 (v1 3), where the loosened 2 s test alone passes 18."""
    v1, v2 = _first_predictable("paper", 40), _first_predictable("paper", 40, WaveDockV2)
    assert np.isfinite(v2).sum() >= 32
    assert np.median(v2) < np.median(v1) - 0.5
    assert _ever_predictable("seastate:3", 40, WaveDockV2).sum() <= 6
    short_only = partial(WaveDock, predictable_m=WaveDockV2.predictable_m, sustain=WaveDockV2.sustain)
    assert _ever_predictable("seastate:3", 40, short_only).sum() >= 12
    assert not _ever_predictable("seastate:5", 20, WaveDockV2).any()


def _held(dock: WaveDock, deck: np.ndarray, over_m: float, follow: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Fly ``dock`` over ``deck`` with the vehicle held ``over_m`` over the deck's highest
    point (``follow``: over the deck itself): which steps it flew, and which started a plan."""
    tracker = CrestTracker(1, STEP_S, SCHEDULES["v3"])
    flew = []
    for up in deck:
        tracker.push(np.array([up]))
        vehicle = (up if follow else deck.max()) + over_m
        dock.command(_kin(np.array([vehicle]), np.array([up])), np.zeros((1, 3)), tracker)
        flew.append(bool(dock.flew[0]))
    flew = np.array(flew)
    return flew, flew & ~np.r_[False, flew[:-1]]


def test_version_2_leaves_a_calm_deck_to_the_network():
    """A 0.1 m deck (standard deviation 0.07 m) forecasts within centimetres, so v1 docks
    on it; v2 leaves decks under ``min_sigma_m`` (the calm descent's 0.1 m) alone."""
    t = np.arange(400) * STEP_S
    calm = 0.125 * _paper_like(t, walk_seed=None) + np.cumsum(np.random.default_rng(2).normal(scale=0.002, size=len(t)))
    assert calm[100:].std() < WaveDockV2.min_sigma_m
    assert _held(WaveDock(1), calm, 1.0)[0].any()
    assert not _held(WaveDockV2(1), calm, 1.0)[0].any()


def test_version_2_starts_no_plan_its_vehicle_cannot_fly():
    """8 m over the deck with the trough at most 3 s ahead, the bounded plan cannot bring the
    vehicle down in time: v1 starts such plans, v2 none. 1 m over, both dock."""
    deck = _paper_like(np.arange(400) * STEP_S, 0)
    assert _held(WaveDock(1), deck, 8.0)[1].any()
    assert not _held(WaveDockV2(1), deck, 8.0)[0].any()
    assert _held(WaveDockV2(1), deck, 1.0)[1].any()


def test_version_2_docks_a_slow_deck_at_any_phase():
    """On a 0.09 Hz deck (forecast acceleration under 0.3 m/s^2) v2 starts plans while the
    deck rises, where v1 waits for a crest to pass (falling, the trough 0.8-3 s ahead). The
    vehicle follows the deck 0.6 m over it; each plan lets go after its touchdown time."""
    t = np.arange(400) * STEP_S
    deck = 0.75 * np.sin(0.55 * t) + np.cumsum(np.random.default_rng(4).normal(scale=0.01, size=len(t)))
    rising = 0.75 * 0.55 * np.cos(0.55 * t) > 0.2  # the wave's own velocity, m/s
    _, v1_starts = _held(WaveDock(1), deck, 0.6, follow=True)
    _, v2_starts = _held(WaveDockV2(1), deck, 0.6, follow=True)
    assert v1_starts.any() and not (v1_starts & rising).any()
    assert (v2_starts & rising).sum() >= 2


def test_the_dock_flies_only_the_vertical_and_a_handover_is_for_good():
    t = np.arange(400) * STEP_S
    deck = _paper_like(t, 0)
    dock = WaveDock(1)
    dock.LOST_M = np.inf  # a vehicle held still leaves any plan: here the handovers are the companion's
    tracker = CrestTracker(1, STEP_S, SCHEDULES["v3"])
    net = np.array([[0.2, -0.1, 0.4]])
    vehicle, docked_at = 2.0, None
    for step, up in enumerate(deck):
        tracker.push(np.array([up]))
        out = dock.command(_kin(np.array([vehicle]), np.array([up])), net, tracker)
        np.testing.assert_array_equal(out[:, :2], net[:, :2])
        if dock.flew[0]:
            docked_at = step if docked_at is None else docked_at
            assert out[0, D] != net[0, D] and abs(out[0, D]) <= 2.5
        else:
            np.testing.assert_array_equal(out, net)
        if docked_at is not None and step == docked_at + 5:
            nan = dock.command(_kin(np.array([vehicle]), np.array([up])), np.full((1, 3), np.nan), tracker)
            assert np.isnan(nan[0, D])  # a non-finite network command stays non-finite
            dock.hand_over(slice(None))
        if docked_at is not None and step > docked_at + 5:
            assert not dock.flew[0] and dock.handed_over[0]
            np.testing.assert_array_equal(out, net)
        vehicle = max(vehicle, up + 1.5)  # held over the deck
    assert docked_at is not None and docked_at >= 100  # after 10 s of deck, not before
    assert dock.flown_steps[0] == 7  # five steps docked, the NaN one, then handed over


def test_the_chain_flies_its_laws_in_turn_and_a_hold_hands_each_over():
    chain = make_descent("calm-fast-v1+wave-dock-v1", 2)
    assert isinstance(chain, DescentChain) and chain.name == "calm-fast-v1+wave-dock-v1"
    assert [type(law).__name__ for law in chain.laws] == ["CalmDescent", "WaveDock"]
    chain.hand_over(np.array([1]))
    assert chain.handed_over.tolist() == [False, True]
    assert all(law.handed_over[1] for law in chain.laws)
    chain.reset(slice(None))
    assert not chain.handed_over.any() and not chain.flown_steps.any()
    assert isinstance(make_descent("wave-dock-v1", 1), WaveDock)
    v2 = make_descent("calm-fast-v1+wave-dock-v2", 1)
    assert isinstance(v2.laws[1], WaveDockV2) and v2.laws[1].name == "wave-dock-v2"
    assert type(make_descent("calm-fast-v1+wave-dock-v1", 1).laws[1]) is WaveDock
    for bad in ("wave-dock-v1+calm-fast-v1", "calm-fast-v1+bogus", "bogus"):
        assert bad not in DESCENT_LAWS
        with pytest.raises(ValueError, match="unknown descent law"):
            make_descent(bad, 1)


def _flown(descent: str, scenario: str, episodes: int, cfg=None, told: bool = True) -> tuple[dict, np.ndarray]:
    """Fly ``descent`` on the shipped network (in ``cfg``, default the scenario's own): the
    summary, and which episodes the dock flew before their touchdown (a batch slot goes on
    flying after its episode ends). ``told=False``: the dock is not told the loop delay."""
    policy = replace(load_policy(SHIPPED_POLICY), descent=descent)
    flew = []  # which vehicles the dock flew at each step

    def factory(n):
        guidance = PpoGuidance(policy, n)
        dock = guidance.descent.laws[1] if isinstance(guidance.descent, DescentChain) else None
        if dock is not None and not told:
            dock.set_loop_delay = lambda *_: None
        step = guidance.accel

        def accel(k, dt_s):
            out = step(k, dt_s)
            flew.append(dock.flew if dock is not None else np.zeros(n, bool))
            return out

        guidance.accel = accel
        return guidance

    cfg = scenario_config(scenario) if cfg is None else cfg
    infos, traj = run_episodes(factory, cfg, episodes, seed=10000, record_trajectories=True)
    before_touchdown = np.isfinite(traj["height_m"][: len(flew)])  # the state each step was flown from
    docked = (np.array(flew) & before_touchdown).any(axis=0)
    return summarise(infos, guidance="ppo", scenario=scenario, seed=10000), docked


@pytest.mark.slow
def test_the_dock_lands_the_paper_case_more_often_and_leaves_the_seas_to_the_network():
    """The shipped chain against the calm descent alone and against version 1, on the
    first 100 validation episodes. Docked before touchdown: v1 on 27 of them, v2 on 57 (the
    tenth session counted 50 for v1, with the steps after touchdown)."""
    with_dock, docked = _flown("calm-fast-v1+wave-dock-v2", "paper", 100)
    v1, v1_docked = _flown("calm-fast-v1+wave-dock-v1", "paper", 100)
    without, _ = _flown("calm-fast-v1", "paper", 100)
    assert docked.mean() > v1_docked.mean() + 0.1
    assert with_dock["success_rate"] > without["success_rate"]
    assert with_dock["success_rate"] >= v1["success_rate"]
    assert with_dock["ttc"]["mean"] < without["ttc"]["mean"]
    sea_dock, sea_docked = _flown("calm-fast-v1+wave-dock-v2", "seastate:5", 60)
    sea, _ = _flown("calm-fast-v1", "seastate:5", 60)
    assert sea_docked.mean() <= 0.05
    assert sea_dock["success_rate"] >= sea["success_rate"] - 0.02
    assert MEMORY_S == 20.0  # the dock's fits are on the tracker's 20 s


def test_a_vehicle_off_its_plan_after_the_trough_or_overdue_waits_for_a_new_plan():
    """A contact the companion calls and the autopilot refuses leaves the vehicle resuming
    well over the plan's gap after its trough (the SITL's seed 7: 0.44 m over a plan 0.12 m
    into the deck drove it down at 1.6 m/s, a 1.89 m/s crash). The dock then gives it to
    the network until a later crest starts a new plan; so it does a vehicle still not down
    ``OVERDUE_S`` after the planned trough."""
    t = np.arange(400) * STEP_S
    deck = _paper_like(t, 0)
    for lost_m, overdue_s in ((WaveDock.LOST_M, np.inf), (np.inf, WaveDock.OVERDUE_S)):
        dock = WaveDock(1)
        dock.LOST_M, dock.OVERDUE_S = lost_m, overdue_s
        flew, _ = _held(dock, deck, 1.0)  # held high
        taus = dock._tau[0]
        flew = flew.astype(int)
        starts = np.flatnonzero(np.diff(flew) == 1) + 1
        stops = np.flatnonzero(np.diff(flew) == -1) + 1
        assert len(starts) >= 2 and len(stops) >= 1 and stops[0] > starts[0]  # it let go, and planned again
        assert not dock.handed_over[0]
        first = (stops[0] - starts[0]) * STEP_S
        if np.isfinite(overdue_s):
            assert first > overdue_s  # the planned trough (0.8-3 s ahead) plus OVERDUE_S
        else:
            assert first < 3.0 + 1.5  # let go soon after its trough
        assert np.isfinite(taus)


def test_version_2_fits_the_vehicles_response_gain_and_plans_with_it():
    """A vehicle answering 80 % of the inner-loop model (the fault matrix's gain -20 % cell):
    v2 fits that gain on the commands sent (the network's, before it docks) and divides
    its plan by it; v1 plans on the nominal model. Offline, on 300 paper validation
    episodes with the gain at 0.8, the dock's landings went from 66 % to 94.5 %
    (docs/training_log.md)."""
    m = discretise(4, STEP_S)
    x = np.zeros(m.n_states)
    v1, v2 = WaveDock(1), WaveDockV2(1)
    tracker = CrestTracker(1, STEP_S, SCHEDULES["v3"])
    rng = np.random.default_rng(5)
    for step in range(150):
        up_cmd = 1.5 * np.sin(0.9 * step * STEP_S) + rng.normal(scale=0.3)
        z = np.zeros((1, 3))
        veh, vel, acc = z.copy(), z.copy(), z.copy()
        veh[0, D], vel[0, D], acc[0, D] = -(x[0] + 5.0), -x[1], -x[2]
        k = Kinematics(veh, vel, acc, z.copy(), z.copy(), z.copy(), np.zeros((1, len(HEAVE_LAGS_S))))
        tracker.push(np.zeros(1))  # a still deck: neither docks, both watch the commands
        for dock in (v1, v2):
            out = dock.command(k, np.array([[0.0, 0.0, -up_cmd]]), tracker)
            assert out[0, D] == -up_cmd
        x = m.ad @ x + m.bd * (0.8 * up_cmd)
    assert v1.gain[0] == 1.0
    assert abs(v2.gain[0] - 0.8) < 0.03
    v2.gain_bounds = (0.9, 1.5)
    assert v2.gain[0] == 0.9  # bounded
    fresh = WaveDockV2(1)
    assert fresh.gain[0] == 1.0  # nominal until the fit has seen enough


def test_version_2_divides_its_plan_by_the_fitted_gain():
    """The same flight, once with the gain fit set to 0.8 at the first docked step: there
    the command is the nominal plan divided by 0.8 (the bounds, which scale with the gain,
    set out of reach)."""
    deck = _paper_like(np.arange(400) * STEP_S, 0)

    def fly(set_gain_at: int | None) -> list[float]:
        dock, tracker, out = WaveDockV2(1, accel_limit_m_s2=50.0), CrestTracker(1, STEP_S, SCHEDULES["v3"]), []
        for step, up in enumerate(deck):
            tracker.push(np.array([up]))
            if step == set_gain_at:
                dock._sxx[:] = 10.0 * dock.MIN_GAIN_DATA
                dock._sxy[:] = 0.8 * dock._sxx
            cmd = dock.command(_kin(np.array([up + 0.4]), np.array([up])), np.zeros((1, 3)), tracker)
            out.append(float(cmd[0, D]) if dock.flew[0] else np.nan)
        return out

    nominal = np.array(fly(None))
    step = int(np.flatnonzero(np.isfinite(nominal))[0])  # the first docked step
    scaled = fly(step)
    np.testing.assert_array_equal(scaled[:step], nominal[:step])
    assert scaled[step] == pytest.approx(nominal[step] / 0.8, rel=1e-6)


@pytest.mark.parametrize("obs_age, late", [(5, 5), (0, 10), (10, 0), (12, 8), (3, 0), (0, 0)])
def test_the_dock_carries_its_vehicle_through_the_loop_delay(obs_age, late):
    """The loop's delay (``set_loop_delay``) split any way between the observation's age
    and the command's lateness (in substeps of 0.01 s): the state the plan starts from is
    the vehicle's where this step's command begins to act on board, and the tracked model
    is the vehicle's at the next observation. The vehicle here is the dock's own model at
    0.01 s, driven by the commands the dock returned, each late by ``late``."""
    sub = 10  # substeps in a guidance step
    fine = discretise(4, STEP_S / sub)
    rng = np.random.default_rng(obs_age * 31 + late)
    sent = rng.uniform(-3.0, 3.0, size=40)  # up, m/s^2: the command returned at step k
    sent[:2] = 0.0  # before the first the dock returns (it has none in its history)
    states = [np.zeros(fine.n_states)]
    for i in range(sub * len(sent) + sub):  # the vehicle, substep i flying the newest arrived command
        k = (i - late) // sub
        u = sent[k] if 0 <= k < len(sent) else 0.0
        states.append(fine.ad @ states[-1] + fine.bd * u)
    dock = WaveDock(1)
    dock.set_loop_delay(0, (obs_age + late) * STEP_S / sub)
    assert dock.loop_delay_s[0] == pytest.approx((obs_age + late) * STEP_S / sub)
    rows, one = np.array([0]), np.ones(1)
    for k in range(2, len(sent) - 2):
        seen = states[sub * k - obs_age]  # the vehicle as observed at step k
        start = dock._advance(seen[:, None], rows, one, dock._lead_q.max(), newest=1)
        np.testing.assert_allclose(start[:, 0], states[sub * k + late], atol=1e-9)
        dock.model_state = seen[:, None].copy()
        out = np.zeros((1, 3))
        out[0, D] = -sent[k]  # down
        dock._track(*(np.array([seen[i]]) for i in (0, 1, 2)), out)
        np.testing.assert_allclose(dock.model_state[:, 0], states[sub * (k + 1) - obs_age], atol=1e-9)


@pytest.mark.slow
def test_told_the_loop_delay_the_dock_lands_a_slow_link_as_often_as_the_network_or_more():
    """Offline as the SITL flies, 50 ms each way and 10 % of the commands lost, on the
    first 100 validation episodes: the dock told the delay (as ``run_episodes`` does, from
    the env's own) lands more often than the dock not told it, and at least as often as
    the network with the calm descent alone (which untold it did not: 77.5 against 83 %
    on 200)."""
    from tools.offline_faults import SITL, cell_settings
    from training.env import env_config

    cfg = scenario_config("paper", env_config({**cell_settings("link:50,10"), **SITL}), "contact")

    def fly(descent: str, told: bool = True) -> float:
        return _flown(descent, "paper", 100, cfg, told)[0]["success_rate"]

    told, untold = fly("calm-fast-v1+wave-dock-v2"), fly("calm-fast-v1+wave-dock-v2", told=False)
    network = fly("calm-fast-v1")
    assert told > untold + 0.05
    assert told >= network


def test_version_3_judges_a_watched_deck_from_the_descents_start_and_starts_plans_only_low():
    """Given 20 s of deck seen before the descent (``watch_deck``), v3's gate passes within
    2 s of the start, where v2's memory starts empty. Held 8 m up it starts no plan,
    held 1 m up it docks; without a watched deck it flies as v2 (the same commands)."""
    deck = _paper_like(np.arange(600) * STEP_S, 0)
    seen, flown = deck[:200], deck[200:260]

    def gate_steps(dock) -> int:
        tracker = CrestTracker(1, STEP_S, SCHEDULES["v3"])
        for step, up in enumerate(flown):
            dock.command(_kin(np.array([up + 8.0]), np.array([up])), np.zeros((1, 3)), tracker)
            if dock._good[0] >= dock.sustain:
                return step
        return len(flown)

    v3 = WaveDockV3(1)
    v3.watch_deck(slice(None), seen)
    assert v3.deck.count[0] == 200 and v3.deck.buf[0, 0] == seen[-1]
    assert gate_steps(v3) <= 20 and not v3.flew.any()  # 8 m up: no plan started
    assert gate_steps(WaveDockV2(1)) == len(flown)  # 6 s of memory: not judged yet
    low = WaveDockV3(1)
    low.watch_deck(slice(None), seen)
    assert _held(low, flown, 1.0, follow=True)[1].any()
    for over in (1.0, 0.4):
        v2_flew, _ = _held(WaveDockV2(1), deck, over, follow=True)
        v3_flew, _ = _held(WaveDockV3(1), deck, over, follow=True)
        np.testing.assert_array_equal(v2_flew, v3_flew)


def test_version_4_starts_its_plan_before_the_crest_of_a_deck_too_fast_to_follow_from_it():
    """A deck heaving 0.85 m at 1.9 rad/s falls from its crest at 3.1 m/s^2, faster than
    the vehicle's 2.5 m/s^2 command limit. Past the crest, v3's plan misses its trough and
    is never started; v4 starts one while the deck still rises, for the trough after the
    crest. On the paper-like deck v4 starts its first plan no later than v3."""
    t = np.arange(400) * STEP_S
    fast = 0.85 * np.sin(1.9 * t)
    rise = np.r_[np.diff(fast), 0.0] > 0

    def starts(dock, deck):
        dock.watch_deck(slice(None), deck[:200])
        return _held(dock, deck[200:], 0.8, follow=True)[1]

    assert not starts(WaveDockV3(1), fast).any()
    v4 = starts(WaveDockV4(1), fast)
    assert v4.any() and rise[200:][v4].all()
    paper = _paper_like(t, 0)
    v3_starts, v4_starts = starts(WaveDockV3(1), paper), starts(WaveDockV4(1), paper)
    assert v3_starts.any() and v4_starts.any() and np.argmax(v4_starts) <= np.argmax(v3_starts)


@pytest.mark.slow
def test_watched_version_4_lands_the_fast_decks_version_3_crashed_on():
    """Offline as the SITL flies, 50 ms each way and 10 % of the commands lost, 20 s of deck
    watched, the first 150 validation episodes: on the decks whose heave peaks over 2 m/s^2
    v4 lands more than v3 (300 episodes: 100 against 85 %), and it lands as many in all."""
    from tools.offline_faults import SITL, cell_settings
    from training.env import env_config

    cfg = scenario_config("paper", env_config({**cell_settings("link:50,10"), **SITL}), "contact")
    n = 150
    landed, fast = {}, np.zeros(n, bool)
    for version in ("v3", "v4"):
        policy = replace(load_policy(SHIPPED_POLICY), descent=f"calm-fast-v1+wave-dock-{version}")

        def watch(core):
            fast[:] |= np.abs(core.pad.acc_ned_m_s2[:, D]) > 2.0
            return core.seen()

        infos, _ = run_episodes(lambda k, p=policy: PpoGuidance(p, k), cfg, n, 10000, observe=watch, watch_s=20.0)
        landed[version] = np.array([i["outcome"] == "landed" for i in infos])
    assert fast.sum() >= 5
    assert landed["v4"][fast].sum() > landed["v3"][fast].sum()
    assert landed["v4"].sum() >= landed["v3"].sum()


def _sea_like(t: np.ndarray, seed: int = 0) -> np.ndarray:
    """Five sinusoids of a sea's band (0.6-0.9 rad/s), 0.6 m in all: two harmonics of one
    frequency cannot forecast it over seconds, a linear predictor of order 12 can."""
    rng = np.random.default_rng(seed)
    omega, amp, phase = rng.uniform(0.6, 0.9, 5), rng.uniform(0.1, 0.2, 5), rng.uniform(0, 2 * np.pi, 5)
    return (amp[:, None] * np.sin(omega[:, None] * t[None] + phase[:, None])).sum(axis=0)


def test_the_linear_predictor_forecasts_a_sum_of_sinusoids_and_not_a_random_walk():
    """A sum of five sinusoids obeys a recurrence of order 10: the order-12 predictor fitted
    on 20 s forecasts its next second within 0.1 mm and 3 s within 5 mm, where the random walk of the paper's
    deck (0.01 m a step) leaves its 1 s test over the 0.02 m bound."""
    t = np.arange(230) * STEP_S
    sea = _sea_like(t)
    past = sea[:200][::-1, None]  # newest first
    coef, rel = ar_fit(past, 12)
    ahead = ar_run(coef, rel, 30)[:, 0] + sea[199]
    miss = np.abs(ahead - sea[200:])
    assert miss[:10].max() < 1e-4 and miss.max() < 5e-3
    decks = np.stack([sea[:200], _paper_like(t[:200], walk_seed=3)], axis=1)[::-1]  # newest first
    err = ar_forecast_error(decks, np.array([200, 200]), lag=10, order=12)
    assert err[0] < 1e-3 < WaveDockV5.follow_predictable_m < err[1]
    assert np.isinf(ar_forecast_error(decks, np.array([50, 50]), lag=10, order=12)).all()  # too few positions


def test_the_predictors_forecast_gives_the_decks_velocity_and_acceleration():
    """The spline through the forecast: rise, velocity and acceleration of the sea-like deck
    at the plan's times, each vehicle at its own loop delay, within 1 mm, 5 mm/s and 2 cm/s^2
    over the first 1.5 s, and the rise within 1 cm over the 3 s horizon."""
    t = np.arange(300) * STEP_S
    decks = np.stack([_sea_like(t, 0), _sea_like(t, 3)], axis=1)
    buf = decks[:200][::-1]
    ahead = ar_ahead(buf, np.array([200, 200]), np.arange(2), 12)
    j = np.arange(1, HORIZON + 1)[:, None] * STEP_S + np.array([0.0, 0.13])[None]
    rise, vel, acc = ahead(j)
    now = t[199]
    for c, seed in enumerate((0, 3)):
        h = 1e-4
        up = partial(_sea_like, seed=seed)
        truth = up(now + j[:, c]) - up(now)
        v = (up(now + j[:, c] + h) - up(now + j[:, c] - h)) / (2 * h)
        a = (up(now + j[:, c] + h) - 2 * up(now + j[:, c]) + up(now + j[:, c] - h)) / h**2
        near = slice(0, 15)  # the plan's first 1.5 s, where its commands act
        np.testing.assert_allclose(rise[near, c], truth[near], atol=1e-3)
        np.testing.assert_allclose(vel[near, c], v[near], atol=5e-3)
        np.testing.assert_allclose(acc[near, c], a[near], atol=2e-2)
        np.testing.assert_allclose(rise[:, c], truth, atol=1e-2)


def test_version_5_follows_a_sea_deck_that_version_4_leaves_to_the_network():
    """Watched 20 s, a vehicle 1 m over the sea-like deck: the wave fit's gate refuses it,
    so v4 never flies; v5 starts a follow plan once the median of its predictor's last 10
    tests passes. On the paper-like deck v5 flies as v4, step for step."""
    t = np.arange(400) * STEP_S

    def flown(dock, deck):
        dock.watch_deck(slice(None), deck[:200])
        return _held(dock, deck[200:], 1.0, follow=True)

    sea = _sea_like(t, 0)
    assert not flown(WaveDockV4(1), sea)[0].any()
    v5 = WaveDockV5(1)
    v5_flew, v5_starts = flown(v5, sea)
    assert v5_starts.any() and np.argmax(v5_starts) >= WaveDockV5.follow_sustain // 2  # a median of 10 tests
    assert v5.follow_steps[0] == v5.flown_steps[0] == v5_flew.sum()  # each step it flew, a follow plan's
    paper = _paper_like(t, 0)
    v5 = WaveDockV5(1)
    np.testing.assert_array_equal(flown(WaveDockV4(1), paper)[0], flown(v5, paper)[0])
    assert v5.flown_steps[0] > 0 and v5.follow_steps[0] == 0  # trough plans only


def test_version_5_hands_a_followed_vehicle_over_for_good():
    """A hold (the companion's stale data) hands the follow plan's vehicle to the network:
    from then on the command passes unchanged."""
    t = np.arange(300) * STEP_S
    sea = _sea_like(t, 3)
    dock = WaveDockV5(1)
    dock.watch_deck(slice(None), sea[:200])
    tracker = CrestTracker(1, STEP_S, SCHEDULES["v3"])
    flew = []
    for i, up in enumerate(sea[200:]):
        if i == 40:
            dock.hand_over(slice(None))
        net = np.array([[0.1, -0.2, 0.3]])
        out = dock.command(_kin(np.array([up + 1.0]), np.array([up])), net, tracker)
        flew.append(bool(dock.flew[0]))
        if i >= 40:
            np.testing.assert_array_equal(out, net)
    assert any(flew[:40]) and not any(flew[40:])


@pytest.mark.slow
def test_watched_version_5_lands_sea_state_3_softer_than_version_4_and_the_paper_case_as_it():
    """The first 60 validation episodes, 20 s watched: on sea state 3 v5 follows the deck
    and its mean impact is under two thirds of v4's (200 episodes: 0.149 against 0.245 m/s),
    landing as often; on the paper case it lands as v4 does."""
    out = {}
    for version in ("v4", "v5"):
        policy = replace(load_policy(SHIPPED_POLICY), descent=f"calm-fast-v1+wave-dock-{version}")
        for scenario in ("seastate:3", "paper"):
            cfg = scenario_config(scenario)
            infos, _ = run_episodes(lambda k, p=policy: PpoGuidance(p, k), cfg, 60, 10000, watch_s=20.0)
            out[version, scenario] = summarise(infos)
    assert out["v5", "seastate:3"]["v_rel_z"]["mean"] < (2 / 3) * out["v4", "seastate:3"]["v_rel_z"]["mean"]
    assert out["v5", "seastate:3"]["success_rate"] >= out["v4", "seastate:3"]["success_rate"]
    assert out["v5", "paper"]["success_rate"] == out["v4", "paper"]["success_rate"]
