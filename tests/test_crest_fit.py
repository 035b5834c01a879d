"""vsqp_common.crest_fit: the fitted crest, the tracker, and the env and the policy law seeing the same."""

from dataclasses import replace

import numpy as np
import pytest

from companion.guidance import PpoGuidance
from companion.observation import get_layout
from companion.policy import Policy
from training.env import LandingCore
from training.evaluate import scenario_config
from vsqp_common.crest_fit import MIN_FIT_S, NOT_FITTED_RMS_M, SCHEDULES, CrestTracker, fit_crest


@pytest.mark.parametrize("omega", [0.5, 0.8, 1.01, 1.3])
def test_the_crest_of_a_two_harmonic_deck_on_a_random_walk(omega):
    """Periods of 5-13 s, off the frequency grid, under the paper's walk: the crest within
    4 cm. (A period longer than the 20 s memory is not fitted: the teacher creeps there.)"""
    rng = np.random.default_rng(1)
    t = -0.1 * np.arange(200)
    wave = 0.8 * np.sin(omega * t + 1.1) + 0.16 * np.sin(2 * omega * t - 0.4)
    oldest_first = np.cumsum(rng.normal(0.0, 0.01, 200))
    walk = (oldest_first - oldest_first[-1])[::-1]  # newest first, zero now: the fit knows the walk's level now
    theta = np.linspace(0.0, 2 * np.pi, 2000)
    crest = (0.8 * np.sin(theta + 1.1) + 0.16 * np.sin(2 * theta - 0.4)).max()
    rise, rms = fit_crest((wave + walk)[:, None], 0.1)
    assert wave[0] + rise[0] == pytest.approx(crest, abs=0.04)
    assert rms[0] == pytest.approx(0.01, abs=0.003)  # the walk's steps, all the fit leaves


@pytest.mark.parametrize("schedule", sorted(SCHEDULES))
def test_the_tracker_says_nothing_fitted_until_it_has_seen_enough(schedule):
    tr = CrestTracker(2, 0.1, SCHEDULES[schedule])
    t = 0.0
    for _ in range(int(MIN_FIT_S / 0.1) - 1):
        tr.push(np.array([np.sin(t), 0.0]))
        t += 0.1
        assert np.all(tr.features()[:, 1] == NOT_FITTED_RMS_M)
    assert tr.features()[0, 0] == pytest.approx(tr.buf[:, 0].max() - tr.buf[0, 0])  # the highest seen, live
    for _ in range(SCHEDULES[schedule].refit_every):
        tr.push(np.array([np.sin(t), 0.0]))
        t += 0.1
    assert tr.features()[0, 1] < 0.01  # fitted: a sine, to the step
    tr.reset(np.array([0]))
    tr.push(np.array([5.0, 0.0]))
    assert tr.features()[0, 1] == NOT_FITTED_RMS_M and tr.buf[-1, 0] == 5.0


@pytest.mark.parametrize("name", ["deckcrestt29-v1", "deckcrestt29-v2", "deckcrestt29-v3"])
def test_the_env_and_the_policy_law_see_the_same_fitted_crest(name):
    layout = get_layout(name)
    n = 4
    cfg = replace(scenario_config("paper", judge="step-end"), observation=layout.name)
    core = LandingCore(n, cfg, seeds=list(range(n)))
    core.reset_envs(np.arange(n))
    rng = np.random.default_rng(0)
    size = layout.size
    w = (rng.normal(size=(16, size)), rng.normal(size=(3, 16)) * 0.3)
    b = (rng.normal(size=16) * 0.1, rng.normal(size=3) * 0.1)
    policy = Policy(layout.name, "tanh", w, b, np.zeros(size), np.ones(size), 10.0, 1e-8)
    law = PpoGuidance(policy, n)
    law.reset(np.arange(n))
    crest = layout.slice("deck_crest")
    for _ in range(80):
        seen = law.observe(core.seen())
        np.testing.assert_allclose(seen[:, crest], core.obs[:, crest], atol=1e-5)
        core.step(np.zeros((n, 3)))


def test_a_finer_schedule_refits_sooner_and_on_more_of_the_deck():
    """After 11-13 s of a deck v1 fits its last 10 s every 5 samples, v2 its last 10 or 12 s
    every 2: over the last 2 s v2's crest moves at each of its refits, v1's at its own."""
    t = 0.1 * np.arange(130)
    up = 0.8 * np.sin(0.7 * t) + 0.003 * np.arange(130) ** 0.5
    seen = {}
    for name in ("v1", "v2"):
        tr = CrestTracker(1, 0.1, SCHEDULES[name])
        crests = []
        for u in up:
            tr.push(np.array([u]))
            crests.append(tr.cached[0, 0] if tr.features()[0, 1] < NOT_FITTED_RMS_M else np.nan)
        seen[name] = np.array(crests)
    changes = {name: np.count_nonzero(np.diff(c[-20:])) for name, c in seen.items()}
    assert 3 <= changes["v1"] <= 4 and 9 <= changes["v2"] <= 10


def test_the_bounded_fit_keeps_the_crest_within_what_the_deck_has_shown():
    """On v2 a slow grid frequency fitted on a short window reads as a trend and puts the
    crest far up (1 % of the training ships' crests over 9-100 m); v3 keeps it between the
    memory's lowest position and its highest plus its range, and is v2 where v2 is there."""
    n, crest = 64, get_layout("deckcrestt29-v3").slice("deck_crest").start
    seen = {}
    for name in ("deckcrestt29-v2", "deckcrestt29-v3"):
        cfg = replace(scenario_config("seastate:3", judge="step-end"), observation=name)
        core = LandingCore(n, cfg, seeds=list(range(n)))
        core.reset_envs(np.arange(n))
        rows = []
        for _ in range(250):
            core.step(np.zeros((n, 3)))
            up = -core.seen().pad_pos_ned_m[:, 2]
            rows.append((core.obs[:, crest].copy(), core.crest.buf.min(axis=0) - up, core.crest.buf.max(axis=0) - up))
        seen[name] = np.array(rows)  # (steps, 3, n): the crest over the deck now, the memory's lowest and highest
    v2, v3 = seen["deckcrestt29-v2"], seen["deckcrestt29-v3"]
    assert v2[:, 0].max() > 10.0  # the unbounded fit's outliers
    low, high = v3[:, 1], v3[:, 2]
    margin = 0.05  # the bound is the memory's at the fit, up to a step before these
    assert np.all(v3[:, 0] <= 2 * high - low + margin) and v3[:, 0].max() < 5.0
    inside = (v2[:, 0] >= v2[:, 1] + margin) & (v2[:, 0] <= 2 * v2[:, 2] - v2[:, 1] - margin)
    np.testing.assert_allclose(v3[:, 0][inside], v2[:, 0][inside], atol=1e-5)
