import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl.ship import (
    PAPER_UNIFORMS,
    SEA_STATES,
    HarmonicShip,
    MotionRecord,
    PaperShipConfig,
    RecordedShip,
    RecordFormatError,
    SpectralShipConfig,
    draw_paper,
    jonswap,
    load_record_csv,
    parse_record_csv,
    walk_normals,
)

RNG = np.random.default_rng(1234)


def make_ship(models, n=16, seed=0):
    ship = HarmonicShip(n, models)
    u = np.random.default_rng(seed).random((n, ship.n_uniforms))
    ship.reset(np.arange(n), u)
    return ship


# --- the paper's model ----------------------------------------------------------------


def test_paper_parameters_within_eq18_ranges():
    cfg = PaperShipConfig()
    d = draw_paper(cfg, RNG.random((5000, PAPER_UNIFORMS)))
    heave = d.amp_m[0, :, 2]
    assert heave.min() >= 0.65 - 1e-12 and heave.max() <= 0.85 + 1e-12
    f = d.omega_rad_s[0] / (2 * math.pi)
    assert f[:, 2].min() >= 0.025 - 1e-12 and f[:, 2].max() <= 0.225 + 1e-12
    assert np.abs(d.amp_m[0, :, :2]).max() <= 0.1 + 1e-12
    assert np.abs(f[:, :2]).max() <= 0.1 + 1e-12
    # the mixed second frequency: twice the frequency at f_mix = 0.2 of the amplitude
    np.testing.assert_allclose(d.amp_m[1], 0.2 * d.amp_m[0])
    np.testing.assert_allclose(d.omega_rad_s[1], 2.0 * d.omega_rad_s[0])


def test_paper_test_case_moves_heave_only():
    ship = make_ship(PaperShipConfig(axes="z"))
    for t in (0.0, 3.3, 17.0):
        s = ship.state(np.full(ship.n, t))
        assert np.all(s.pos_ned_m[:, :2] == 0) and np.all(s.vel_ned_m_s[:, :2] == 0)
        assert np.abs(s.pos_ned_m[:, 2]).max() > 0.1


def test_random_walk_steps_have_the_paper_size():
    cfg = PaperShipConfig(heave_amp_m=0.0, amp_spread_m=0.0, rw_step_m=0.01)
    ship = make_ship(cfg, n=200)
    p0 = ship.state(np.zeros(200)).pos_ned_m
    p1 = ship.state(np.full(200, 0.1)).pos_ned_m
    steps = p1 - p0
    assert np.std(steps) == pytest.approx(0.01, rel=0.1)
    # velocity over a knot interval is the step over 0.1 s
    v = ship.state(np.full(200, 0.05)).vel_ned_m_s
    np.testing.assert_allclose(v, steps / 0.1, atol=1e-9)


def test_walk_is_the_same_in_any_batch():
    keys = np.array([11, 2**40 + 5, 77], dtype=np.int64)
    knots = np.array([1, 5, 300])
    alone = np.array([walk_normals(keys[i : i + 1], knots[i : i + 1])[0] for i in range(3)])
    np.testing.assert_array_equal(walk_normals(keys, knots), alone)


@pytest.mark.parametrize(
    "models",
    [
        PaperShipConfig(),
        SpectralShipConfig(sea_state=4),
        (PaperShipConfig(), SpectralShipConfig(sea_state=3), SpectralShipConfig(hs_m=2.0, tp_s=9.0)),
    ],
)
@pytest.mark.parametrize("dt_s", [0.1, 0.01])
def test_advance_equals_closed_form(models, dt_s):
    ship = make_ship(models)
    steps = int(round(12.0 / dt_s))
    for _ in range(steps):
        s = ship.advance(dt_s)
    ref = ship.state(ship.t_s)
    for got, want in zip(s, ref, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-8)


@pytest.mark.parametrize("models", [PaperShipConfig(), (PaperShipConfig(), SpectralShipConfig(sea_state=5))])
def test_past_heave_is_the_closed_forms_down_position_before_time_zero(models):
    ship = make_ship(models, n=6)
    ago, index = 0.1 * np.arange(43), np.array([1, 4, 5])
    want = ship.state(np.repeat(-ago, index.size), np.tile(index, ago.size)).pos_ned_m[:, 2]
    np.testing.assert_allclose(ship.past_heave_m(ago, index), want.reshape(ago.size, index.size), atol=1e-12)
    assert np.ptp(ship.past_heave_m(ago, index)) > 0.1  # the deck moved


def test_harmonic_velocity_and_acceleration_are_derivatives():
    ship = make_ship((PaperShipConfig(rw_step_m=0.0), SpectralShipConfig(sea_state=5)))
    t, h = np.full(ship.n, 7.3), 1e-5
    s = ship.state(t)
    sp, sm = ship.state(t + h), ship.state(t - h)
    np.testing.assert_allclose(s.vel_ned_m_s, (sp.pos_ned_m - sm.pos_ned_m) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(s.acc_ned_m_s2, (sp.vel_ned_m_s - sm.vel_ned_m_s) / (2 * h), atol=1e-5)


@pytest.mark.parametrize("models", [PaperShipConfig(), (PaperShipConfig(), SpectralShipConfig(sea_state=4))])
def test_reset_of_some_episodes_leaves_the_others(models):
    ship = make_ship(models, n=8)
    for _ in range(30):
        ship.advance(0.1)
    before = ship.state(ship.t_s)
    fresh = ship.reset(np.array([2, 5]), np.random.default_rng(9).random((2, ship.n_uniforms)))
    for got, want in zip(fresh, ship.state(np.zeros(2), np.array([2, 5])), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)  # the new episodes at their time zero
    after = ship.advance(0.0)
    keep = [0, 1, 3, 4, 6, 7]
    np.testing.assert_allclose(after.pos_ned_m[keep], before.pos_ned_m[keep], atol=1e-12)
    assert np.all(ship.t_s[[2, 5]] == 0.0)


# --- spectral seas --------------------------------------------------------------------


def test_jonswap_integrates_to_significant_wave_height():
    w = np.linspace(0.01, 10, 200_000)
    for hs, tp in ((1.0, 8.0), (3.0, 10.0)):
        m0 = np.trapezoid(jonswap(w, hs, tp, 3.3), w)
        assert 4 * math.sqrt(m0) == pytest.approx(hs, rel=0.05)


def test_spectral_heave_statistics():
    # A stiff hull (short natural period) follows the waves: 4 std(heave) ~ Hs.
    cfg = SpectralShipConfig(hs_m=2.0, tp_s=9.0, heave_period_s=0.5, n_harmonics=64)
    ship = make_ship(cfg, n=64)
    t = np.arange(0, 600, 0.5)
    z = np.array([ship.state(np.full(64, tt)).pos_ned_m[:, 2] for tt in t])
    assert 4 * z.std() == pytest.approx(2.0, rel=0.1)
    assert np.all(ship.state(np.zeros(64)).pos_ned_m[:, :2] == 0)


@pytest.mark.parametrize("code", sorted(SEA_STATES))
def test_sea_state_draws_in_band(code):
    cfg = SpectralShipConfig(sea_state=code, heave_period_s=0.5)
    ship = make_ship(cfg, n=400)
    amp = ship.amp_m[:, :, 2]
    assert np.all(amp >= 0)
    (hs_lo, hs_hi), _ = SEA_STATES[code]
    hs = 4 * np.sqrt(0.5 * (amp**2).sum(axis=0))  # per episode, from the harmonics
    assert hs.min() > 0.8 * hs_lo and hs.max() < 1.1 * hs_hi


def test_bad_ship_configs_raise():
    with pytest.raises(ValueError, match="axes"):
        PaperShipConfig(axes="zq")
    with pytest.raises(ValueError, match="sea_state"):
        SpectralShipConfig(sea_state=9)
    with pytest.raises(ValueError, match="lowpass_alpha"):
        PaperShipConfig(lowpass_alpha=0.5)


# --- recorded motion ------------------------------------------------------------------


def csv_lines(t, heave, header="time_s,heave_m"):
    return [header] + [f"{a:.4f},{b:.6f}" for a, b in zip(t, heave, strict=True)]


def test_record_parses_and_converts_heave_to_down():
    rec = parse_record_csv(csv_lines([0, 0.2, 0.4, 0.6], [1.0, 0.5, 0.0, -0.5]), "r.csv")
    np.testing.assert_allclose(rec.pos_ned_m[:, 2], [-1.0, -0.5, 0.0, 0.5])
    assert rec.segments == ((0, 4),)


def test_record_with_surge_and_sway():
    lines = ["time_s,surge_m,heave_m,sway_m", "0,1,2,3", "1,1,2,3", "2,1,2,3"]
    rec = parse_record_csv(lines, "r.csv")
    np.testing.assert_allclose(rec.pos_ned_m[0], [1.0, 3.0, -2.0])


def test_record_splits_at_gaps():
    t = np.concatenate([np.arange(0, 10, 0.2), np.arange(20, 30, 0.2)])
    rec = parse_record_csv(csv_lines(t, np.sin(t)), "r.csv")
    assert len(rec.segments) == 2
    assert rec.segments[0] == (0, 50)


@pytest.mark.parametrize(
    ("lines", "match"),
    [
        (["time_s,heave_m", "0,1", "0.2,x", "0.4,1"], r"r\.csv:3: heave_m is not a number"),
        (["time_s,heave_m", "0,1", "0.2,nan", "0.4,1"], r"r\.csv:3: heave_m is not finite"),
        (["time_s,heave_m", "0,1", "0,1", "0.4,1"], r"r\.csv:3: time_s must increase"),
        (["time_s,heave_m", "0,1", "0.2", "0.4,1"], r"r\.csv:3: expected 2 fields"),
        (["time_s,heave_m,roll_deg", "0,1,2"], r"r\.csv:1: unknown column 'roll_deg'"),
        (["time,heave_m", "0,1"], r"r\.csv:1: unknown column 'time'"),
        (["heave_m", "0"], r"r\.csv:1: missing column 'time_s'"),
        ([], r"r\.csv:1: empty file"),
        (["time_s,heave_m", "0,1"], r"r\.csv: needs at least 3 samples"),
    ],
)
def test_malformed_records_name_file_and_line(lines, match):
    with pytest.raises(RecordFormatError, match=match):
        parse_record_csv(lines, "r.csv")


def test_load_record_names_missing_file(tmp_path):
    with pytest.raises(RecordFormatError, match="nope.csv: cannot read"):
        load_record_csv(tmp_path / "nope.csv")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.text(alphabet="0123456789.,-+eE naix\t", max_size=20), max_size=12))
def test_record_parser_only_raises_its_own_error(body):
    try:
        rec = parse_record_csv(["time_s,heave_m", *body], "fuzz.csv")
    except RecordFormatError:
        return
    assert np.all(np.isfinite(rec.pos_ned_m)) and np.all(np.diff(rec.time_s) > 0)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-5, 5, allow_nan=False), min_size=3, max_size=40),
    st.floats(0.05, 1.0),
)
def test_record_round_trip(heave, dt):
    t = np.arange(len(heave)) * dt
    rec = parse_record_csv(csv_lines(t, heave), "p.csv")
    np.testing.assert_allclose(-rec.pos_ned_m[:, 2], heave, atol=1e-6)
    written = [float(f"{x:.4f}") for x in t]  # as csv_lines wrote them: np.round may round a half the other way
    np.testing.assert_allclose(rec.time_s, written)


def sampled_sine_record(rate_hz=5.0, duration_s=200.0, freq_hz=0.125, amp_m=0.5) -> MotionRecord:
    t = np.arange(0, duration_s, 1 / rate_hz)
    return parse_record_csv(csv_lines(t, amp_m * np.sin(2 * np.pi * freq_hz * t)), "sine.csv")


def test_recorded_interpolation_passes_samples_and_has_smooth_velocity():
    rec = sampled_sine_record()
    ship = RecordedShip(4, rec, horizon_s=40.0)
    ship.set_offsets(np.arange(4), np.array([0.0, 0.25, 0.5, 0.75]))
    # at the sample times the interpolant is the record
    t0 = ship.t0_s
    k = np.searchsorted(rec.time_s, t0)
    s = ship.state(rec.time_s[k] - t0)
    np.testing.assert_allclose(s.pos_ned_m[:, 2], rec.pos_ned_m[k, 2], atol=1e-9)
    # velocity between samples: the derivative of the sine, within interpolation error
    w = 2 * np.pi * 0.125
    tt = np.full(4, 10.07)
    s = ship.state(tt)
    expect = -0.5 * w * np.cos(w * (t0 + tt))
    np.testing.assert_allclose(s.vel_ned_m_s[:, 2], expect, atol=0.01)
    for _ in range(100):
        a = ship.advance(0.1)
    np.testing.assert_allclose(a.pos_ned_m, ship.state(np.full(4, 10.0)).pos_ned_m, atol=1e-9)
    ago = np.array([0.0, 0.5, 2.0])  # the record before each episode's start
    past = ship.past_heave_m(ago, np.array([1, 3]))
    np.testing.assert_allclose(past[:, 0], -0.5 * np.sin(w * (t0[1] - ago)), atol=0.01)
    np.testing.assert_allclose(past[:, 1], -0.5 * np.sin(w * (t0[3] - ago)), atol=0.01)


def test_recorded_offsets_stay_inside_gap_free_segments():
    t = np.concatenate([np.arange(0, 100, 0.2), np.arange(500, 560, 0.2), np.arange(600, 620, 0.2)])
    rec = parse_record_csv(csv_lines(t, np.sin(t)), "r.csv")
    ship = RecordedShip(500, rec, horizon_s=40.0)
    ship.reset(np.arange(500), np.random.default_rng(0).random((500, 1)))
    start = ship.t0_s
    in_first = (start >= 0) & (start + 40 <= 99.8 + 1e-9)
    in_second = (start >= 500) & (start + 40 <= 559.8 + 1e-9)
    assert np.all(in_first | in_second)  # the 20 s third segment is too short
    assert in_second.mean() == pytest.approx(19.8 / (59.8 + 19.8), abs=0.06)
    assert np.all(np.isfinite(ship.state(np.full(500, 40.0)).pos_ned_m))


def test_record_too_short_for_horizon_raises():
    rec = sampled_sine_record(duration_s=30.0)
    with pytest.raises(RecordFormatError, match="longer than the episode horizon"):
        RecordedShip(2, rec, horizon_s=40.0)


def test_measured_record_loads(usv_record_csv):
    rec = load_record_csv(usv_record_csv)
    assert len(rec.segments) >= 10
    ship = RecordedShip(32, rec, horizon_s=40.2)
    ship.reset(np.arange(32), np.random.default_rng(0).random((32, 1)))
    for _ in range(402):
        s = ship.advance(0.1)
    assert np.all(np.isfinite(s.pos_ned_m)) and np.abs(s.pos_ned_m[:, 2]).max() < 2.0


@pytest.mark.parametrize("models", [PaperShipConfig(), SpectralShipConfig(sea_state=4)])
def test_tabulated_ship_equals_stepping(models):
    from sitl.ship import TabulatedShip

    a, b = make_ship(models, n=1), make_ship(models, n=1)
    tab = TabulatedShip(b, 0.01, block=70)
    for _ in range(500):
        x, y = a.advance(0.01), tab.advance(0.01)
    for got, want in zip(y, x, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-9)
    assert tab.t_s[0] == pytest.approx(5.0)
    with pytest.raises(ValueError, match="multiples"):
        tab.advance(0.015)


def test_walk_closed_form_for_one_episode_matches_general_path():
    from sitl.ship import walk_at_knot

    key = np.full(5, 123456789, dtype=np.int64)
    step = np.full((5, 3), 0.01)
    knots = np.array([0, 3, 10, 57, 400])
    fast = walk_at_knot(key, step, knots)
    slow = np.array([walk_at_knot(key[i : i + 1], step[i : i + 1], knots[i : i + 1])[0] for i in range(5)])
    mixed = walk_at_knot(np.array([123456789, 5] * 3, dtype=np.int64)[:5], step, knots)
    np.testing.assert_allclose(fast, slow, atol=1e-12)
    np.testing.assert_allclose(mixed[[0, 2, 4]], fast[[0, 2, 4]], atol=1e-12)
