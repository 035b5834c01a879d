import numpy as np
import pytest

from companion.observation import (
    ACCEL_LIMIT_NED_M_S2,
    ELAPSED_CAP_S,
    HEAVE_LAGS_S,
    LAYOUTS,
    accel_to_action,
    action_to_accel,
    build_observation,
    get_layout,
)
from vsqp_common.crest_fit import SCHEDULES

RNG = np.random.default_rng(3)


def kin(n=5):
    return [RNG.normal(size=(n, 3)) for _ in range(6)]


def test_paper_layout_is_eq11():
    vp, vv, va, pp, pv, pa = kin()
    obs = build_observation("paper9-v1", vp, vv, va, pp, pv, pa)
    assert obs.shape == (5, 9) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[:, 0:3], vp - pp, rtol=1e-6)
    np.testing.assert_allclose(obs[:, 3:6], vv - pv, rtol=1e-6)
    np.testing.assert_allclose(obs[:, 6:9], va, rtol=1e-6)


def test_deck_layout_appends_heave_terms():
    vp, vv, va, pp, pv, pa = kin()
    obs = build_observation("deck12-v1", vp, vv, va, pp, pv, pa)
    lay = get_layout("deck12-v1")
    np.testing.assert_allclose(obs[:, :9], build_observation("paper9-v1", vp, vv, va, pp, pv, pa))
    np.testing.assert_allclose(obs[:, lay.slice("pad_vel_d")][:, 0], pv[:, 2], rtol=1e-6)
    np.testing.assert_allclose(obs[:, lay.slice("pad_acc_d")][:, 0], pa[:, 2], rtol=1e-6)
    np.testing.assert_allclose(obs[:, lay.slice("vel_d")][:, 0], vv[:, 2], rtol=1e-6)


def test_history_layout_appends_the_heave_history():
    vp, vv, va, pp, pv, pa = kin()
    hist = RNG.normal(size=(5, len(HEAVE_LAGS_S)))
    obs = build_observation("deckhist20-v1", vp, vv, va, pp, pv, pa, hist)
    np.testing.assert_allclose(obs[:, :12], build_observation("deck12-v1", vp, vv, va, pp, pv, pa))
    np.testing.assert_allclose(obs[:, get_layout("deckhist20-v1").slice("pad_heave_hist_d")], hist, rtol=1e-6)
    with pytest.raises(ValueError, match="heave history"):
        build_observation("deckhist20-v1", vp, vv, va, pp, pv, pa)


def test_timed_layout_appends_the_time_guided_capped():
    vp, vv, va, pp, pv, pa = kin()
    hist, cmd = RNG.normal(size=(5, len(HEAVE_LAGS_S))), RNG.normal(size=(5, 2, 3))
    elapsed = np.array([0.0, 0.1, 12.3, ELAPSED_CAP_S, 55.0])
    obs = build_observation("deckhistcmdt27-v1", vp, vv, va, pp, pv, pa, hist, cmd, elapsed)
    np.testing.assert_allclose(obs[:, :26], build_observation("deckhistcmd26-v1", vp, vv, va, pp, pv, pa, hist, cmd))
    np.testing.assert_allclose(obs[:, 26], [0.0, 0.1, 12.3, ELAPSED_CAP_S, ELAPSED_CAP_S], rtol=1e-6)
    with pytest.raises(ValueError, match="time guided"):
        build_observation("deckhistcmdt27-v1", vp, vv, va, pp, pv, pa, hist, cmd)


def test_the_crest_layout_appends_the_fitted_crest_to_the_timed_one():
    vp, vv, va, pp, pv, pa = kin()
    n = len(vp)
    hist, cmd, elapsed = np.zeros((n, len(HEAVE_LAGS_S))), np.ones((n, 2, 3)), np.arange(n, dtype=float)
    crest = np.column_stack([np.linspace(0.1, 0.5, n), np.full(n, 0.01)])
    obs = build_observation("deckcrestt29-v1", vp, vv, va, pp, pv, pa, hist, cmd, elapsed, deck_crest=crest)
    np.testing.assert_allclose(
        obs[:, :27], build_observation("deckhistcmdt27-v1", vp, vv, va, pp, pv, pa, hist, cmd, elapsed)
    )
    np.testing.assert_allclose(obs[:, 27:], crest, rtol=1e-6)
    with pytest.raises(ValueError, match="fitted crest"):
        build_observation("deckcrestt29-v1", vp, vv, va, pp, pv, pa, hist, cmd, elapsed)


def test_single_state_is_a_batch_of_one():
    vp, vv, va, pp, pv, pa = (x[0] for x in kin())
    assert build_observation("paper9-v1", vp, vv, va, pp, pv, pa).shape == (1, 9)


def test_layout_sizes_and_unknown_layout():
    assert {k: v.size for k, v in LAYOUTS.items()} == {
        "paper9-v1": 9,
        "deck12-v1": 12,
        "deckhist20-v1": 20,
        "deckcmd18-v1": 18,
        "deckhistcmd26-v1": 26,
        "deckhistcmdt27-v1": 27,
        "deckcrestt29-v1": 29,
        "deckcrestt29-v2": 29,
        "deckcrestt29-v3": 29,
    }
    assert {lay.crest_fit for lay in LAYOUTS.values()} <= set(SCHEDULES)  # each names a known fit schedule
    assert LAYOUTS["deckcrestt29-v2"].fields == LAYOUTS["deckcrestt29-v1"].fields == LAYOUTS["deckcrestt29-v3"].fields
    with pytest.raises(ValueError, match="unknown observation layout"):
        get_layout("paper10")


def test_action_scaling_clips_and_inverts():
    a = np.array([[0.5, -2.0, 1.0]])
    acc = action_to_accel(a)
    np.testing.assert_allclose(acc, [[0.5 * 2.0, -2.0, 2.5]])
    assert a[0, 1] == -2.0  # input untouched
    np.testing.assert_allclose(accel_to_action(acc), [[0.5, -1.0, 1.0]])
    np.testing.assert_allclose(action_to_accel(np.ones(3)), ACCEL_LIMIT_NED_M_S2)


def test_the_pd_horizontal_centres_on_the_relative_state():
    """``pd-v1``: -1.0 rel_pos - 1.6 rel_vel on N and E, clipped to the limits; the
    vertical command untouched; an unknown law is refused."""
    from companion.observation import fly_horizontal, horizontal_pd

    obs = build_observation(
        "deck12-v1",
        [[0.5, -0.25, -3.0]],
        [[0.1, 0.0, 0.4]],
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
    )
    np.testing.assert_allclose(horizontal_pd(obs), [[-0.5 - 0.16, 0.25]], atol=1e-6)
    far = obs.copy()
    far[0, 0] = 30.0
    assert horizontal_pd(far)[0, 0] == -ACCEL_LIMIT_NED_M_S2[0]
    accel = np.array([[1.0, 1.0, -2.0]])
    assert fly_horizontal("policy", obs, accel.copy()).tolist() == accel.tolist()
    flown = fly_horizontal("pd-v1", obs, accel.copy())
    assert flown[0, 2] == -2.0 and np.allclose(flown[:, :2], horizontal_pd(obs))
    with pytest.raises(ValueError, match="unknown horizontal law 'lqr'"):
        fly_horizontal("lqr", obs, accel)
