"""Tests for tools.import_ship_data (measured heave -> recorded-motion CSV)."""

from __future__ import annotations

import csv
import math
import os
import re
import stat
import tempfile
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tools import import_ship_data as isd
from tools.import_ship_data import DataImportError, ImportStats, Segment

DATA_DIR = isd.DEFAULT_SRC_DIR
HAVE_DATA = (DATA_DIR / "spotter_pnnl").is_dir() and (DATA_DIR / "usv_qixing_rtk").is_dir()
needs_data = pytest.mark.skipif(not HAVE_DATA, reason=f"{DATA_DIR} not present")

T0_UNIX_S = 1_700_000_000.0
LOADER_GAP_FACTOR = 3.0  # what the (independent) loader uses


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------


def loader_split(time_s: np.ndarray) -> list[np.ndarray]:
    """Split the way the record loader does: at intervals > 3x the median."""
    dt = np.diff(time_s)
    cut = np.flatnonzero(dt > LOADER_GAP_FACTOR * np.median(dt)) + 1
    return np.split(np.arange(time_s.size), cut)


def read_record(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with open(path) as fh:
        assert fh.readline().strip() == "time_s,heave_m"
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data[:, 0], data[:, 1]


def write_usv_csv(path: Path, rows: list[tuple]) -> Path:
    """rows: (session, t_unix, fix, alt) -> a file in the parsed-USV layout."""
    with open(path, "w", newline="") as fh:
        fh.write(
            "session,t_unix_utc_s,lat_deg,lon_deg,gga_fix_quality,n_sat,hdop,alt_msl_m,sog_knots,heading_true_deg\n"
        )
        for s, t, fix, alt in rows:
            alt_txt = alt if isinstance(alt, str) else f"{alt:.4f}"
            fh.write(f"{s},{t:.2f},22.567,114.532,{fix},25,0.6,{alt_txt},0.05,236.6\n")
    return path


def usv_rows(session: int, t_start: float, duration_s: float, heave_fn, fix: int = 4):
    t = t_start + np.arange(int(round(duration_s / isd.USV_DT_S)) + 1) * isd.USV_DT_S
    return [(session, ti, fix, float(heave_fn(ti - t_start))) for ti in t]


def write_spotter_csv(path: Path, t: np.ndarray, z_mm: np.ndarray, flags=None, crlf: bool = False) -> Path:
    flags = [""] * len(t) if flags is None else flags
    nl = "\r\n" if crlf else "\n"
    with open(path, "w", newline="") as fh:
        fh.write("millis,GPS_Epoch_Time(s),outx(mm),outy(mm),outz(mm)" + nl)
        for i, (ti, zi, fl) in enumerate(zip(t, z_mm, flags, strict=True)):
            fh.write(f"{40000 + 400 * i},{ti:.2f},1.00,-2.00,{zi:.2f},{fl or ' '}{nl}")
    return path


def fit_amplitude(t: np.ndarray, x: np.ndarray, f_hz: float) -> float:
    w = 2 * np.pi * f_hz * t
    a = np.column_stack((np.sin(w), np.cos(w)))
    coef, *_ = np.linalg.lstsq(a, x, rcond=None)
    return float(np.hypot(*coef))


def check_segments(segments: list[Segment], min_duration_s: float) -> None:
    assert segments
    for s in segments:
        assert np.all(np.diff(s.time_s) > 0), s.source
        assert np.all(np.isfinite(s.heave_up_m)), s.source
        assert abs(float(np.mean(s.heave_up_m))) < 0.05, s.source
        assert s.duration_s >= min_duration_s, s.source
    for a, b in zip(segments, segments[1:], strict=False):
        assert b.start_s > a.end_s, (a.source, b.source)


# ---------------------------------------------------------------------------
# Real data
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def spotter_real():
    stats = ImportStats()
    return isd.import_spotter(DATA_DIR, stats=stats), stats


@pytest.fixture(scope="module")
def usv_real():
    stats = ImportStats()
    return isd.import_usv(DATA_DIR, stats=stats), stats


@needs_data
@pytest.mark.parametrize("which", ["spotter_real", "usv_real"])
def test_real_data_segments_are_clean(which, request, tmp_path):
    segments, stats = request.getfixturevalue(which)
    check_segments(segments, isd.DEFAULT_MIN_DURATION_S)
    assert stats.rows_bad_value == 0
    # Round trip through the CSV: the loader sees exactly these segments.
    out = isd.write_record_csv(tmp_path / "rec.csv", segments)
    t, z = read_record(out)
    assert np.all(np.diff(t) > 0)
    pieces = loader_split(t)
    assert [p.size for p in pieces] == [s.time_s.size for s in segments]
    assert t[0] == 0.0
    assert np.isclose(t[-1], segments[-1].end_s - segments[0].start_s, atol=1e-3)


@needs_data
def test_real_usv(usv_real):
    segments, stats = usv_real
    assert max(float(np.max(np.abs(s.heave_up_m))) for s in segments) < 2.0
    assert stats.rows_not_rtk == 25  # session 21's non-RTK rows
    assert sorted(stats.sessions_dropped_overlap) == ["19", "2"]  # duplicates of 20 and 1
    sources = " ".join(s.source for s in segments)
    assert "session 21 " in sources  # kept, without its jump
    assert "session 2 " not in sources and "session 19 " not in sources
    assert all(s.hm0_m >= isd.DEFAULT_MIN_HM0_USV_M for s in segments)
    assert all(np.isclose(s.dt_s, isd.USV_DT_S) for s in segments)


@needs_data
def test_real_spotter_has_no_flagged_rows(spotter_real):
    segments, stats = spotter_real
    flagged_cs, unflagged = set(), 0
    for path in isd.spotter_files(DATA_DIR):
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))[1:]
        for r in rows:
            if r[5].strip():
                flagged_cs.add(round(float(r[1]) * 100))
            else:
                unflagged += 1
    kept = np.concatenate([s.time_s for s in segments])
    assert kept.size <= unflagged
    assert stats.rows_flagged == len(flagged_cs) == 607
    kept_cs = set(np.round(kept * 100).astype(np.int64).tolist())
    assert not (kept_cs & flagged_cs)
    assert stats.files == 3 and not stats.files_without_loc
    assert max(float(np.max(np.abs(s.heave_up_m))) for s in segments) < isd.SPOTTER_MAX_ABS_HEAVE_M


@needs_data
def test_real_spotter_screens_remove_non_wave_data(spotter_real):
    segments, stats = spotter_real
    assert stats.rows_carried > 0 and stats.rows_long_period > 0
    # Boat transits of the 2025 buoy (5-8 m/s in its LOC track) and the Clallam
    # handling burst with 10 m spikes are gone.
    kept = np.concatenate([s.time_s for s in segments])
    windows = [
        ("2025-01-10T20:30", "2025-01-10T20:38"),
        ("2025-01-10T21:04", "2025-01-10T21:11"),
        ("2025-01-10T23:09", "2025-01-10T23:20"),
        ("2021-09-04T14:23", "2021-09-04T14:26"),
    ]
    for a, b in windows:
        t_a, t_b = (datetime.fromisoformat(x + "+00:00").timestamp() for x in (a, b))
        assert not np.any((kept >= t_a) & (kept <= t_b)), (a, b)
    # What is left is wave-like: spectral peak well below the 14 s screen.
    for summ in isd.summarize(segments):
        assert summ.tp_s < isd.LONG_PERIOD_S, summ


@needs_data
def test_real_spotter_screens_can_be_disabled():
    stats = ImportStats()
    files = [p for p in isd.spotter_files(DATA_DIR) if "20210819" in p.name]
    segs = isd.import_spotter(files=files, max_long_period_fraction=None, max_speed_m_s=None, stats=stats)
    assert segs and stats.rows_long_period == 0 and stats.rows_carried == 0
    # ...while the default rejects this whole (handling) file.
    assert isd.import_spotter(files=files) == []


# ---------------------------------------------------------------------------
# Synthetic data
# ---------------------------------------------------------------------------

WAVE_HZ = 0.125
WAVE_AMP_M = 0.3


M2_PERIOD_S = 44_712.0


def tide_plus_wave(t_rel_s):
    """A 2 m M2 tide near mid-flood, a 2 m/h drift ramp, and an 8 s swell."""
    tide = 2.0 * np.sin(2 * np.pi * (t_rel_s + 3000.0) / M2_PERIOD_S) + 2.0 * t_rel_s / 3600.0
    return tide + WAVE_AMP_M * np.sin(2 * np.pi * WAVE_HZ * t_rel_s + 0.3)


@pytest.mark.parametrize("dataset", ["usv", "spotter"])
def test_synthetic_tide_removed_wave_kept(tmp_path, dataset):
    duration_s = 900.0
    stats = ImportStats()
    if dataset == "usv":
        path = write_usv_csv(tmp_path / isd.USV_FILE, usv_rows(7, T0_UNIX_S, duration_s, tide_plus_wave))
        segs = isd.import_usv(path, min_hm0_m=0.0, stats=stats)
    else:
        t = T0_UNIX_S + np.arange(int(duration_s / isd.SPOTTER_DT_S) + 1) * isd.SPOTTER_DT_S
        z_mm = 1000.0 * tide_plus_wave(t - T0_UNIX_S)
        write_spotter_csv(tmp_path / "x_FLT.csv", t, z_mm)
        segs = isd.import_spotter(tmp_path, stats=stats)
        assert stats.files_without_loc == ["x_FLT.csv"]
        assert stats.rows_settling > 0
    assert len(segs) == 1
    seg = segs[0]
    t_rel = seg.time_s - T0_UNIX_S
    amp = fit_amplitude(t_rel, seg.heave_up_m, WAVE_HZ)
    assert amp == pytest.approx(WAVE_AMP_M, rel=0.05)
    wave = WAVE_AMP_M * np.sin(2 * np.pi * WAVE_HZ * t_rel + 0.3)
    residual = seg.heave_up_m - wave
    assert np.max(np.abs(residual)) < 0.03  # tide and ramp gone, edges included
    inner = (seg.time_s > seg.start_s + 60) & (seg.time_s < seg.end_s - 60)
    assert np.max(np.abs(residual[inner])) < 0.002
    assert abs(float(np.mean(seg.heave_up_m))) < 0.01
    assert seg.hm0_m == pytest.approx(4 * WAVE_AMP_M / math.sqrt(2), rel=0.05)


def test_dropped_row_splits_and_shows_as_gap(tmp_path):
    rows = usv_rows(3, T0_UNIX_S, 600.0, lambda t: 0.2 * np.sin(2 * np.pi * 0.15 * t))
    del rows[1500]  # t = 300 s
    path = write_usv_csv(tmp_path / isd.USV_FILE, rows)
    segs = isd.import_usv(path, min_hm0_m=0.0)
    assert len(segs) == 2
    out = isd.write_record_csv(tmp_path / "rec.csv", segs)
    t, _ = read_record(out)
    dt = np.diff(t)
    i = int(np.argmax(dt))
    assert dt[i] > LOADER_GAP_FACTOR * np.median(dt)
    gap_at = T0_UNIX_S + 300.0 - segs[0].start_s  # the dropped row, in record time
    assert t[i] < gap_at < t[i + 1]
    assert len(loader_split(t)) == 2


def test_flagged_row_splits_spotter(tmp_path):
    t = T0_UNIX_S + np.arange(2000) * isd.SPOTTER_DT_S  # 800 s
    z_mm = 200.0 * np.sin(2 * np.pi * 0.2 * (t - T0_UNIX_S))
    flags = [""] * t.size
    flags[1200] = "V"  # at 480 s, after the 120 s settling time
    write_spotter_csv(tmp_path / "a_FLT.CSV", t, z_mm, flags, crlf=True)
    stats = ImportStats()
    segs = isd.import_spotter(tmp_path, stats=stats)
    assert stats.rows_flagged == 1
    assert len(segs) == 2
    assert segs[0].end_s < t[1200] < segs[1].start_s
    assert segs[1].start_s - segs[0].end_s > 2 * isd.EDGE_TRIM_S


def test_non_rtk_and_duplicate_timestamps_are_dropped(tmp_path):
    rows = usv_rows(21, T0_UNIX_S, 700.0, lambda t: 0.2 * np.sin(2 * np.pi * 0.4 * t))
    for k in range(10, 25):  # a non-RTK jump of tens of metres
        s, t, _, _ = rows[k]
        rows[k] = (s, t, 5, 30.0)
    rows.insert(2000, rows[1999])  # duplicate timestamp
    path = write_usv_csv(tmp_path / isd.USV_FILE, rows)
    stats = ImportStats()
    segs = isd.import_usv(path, min_hm0_m=0.0, stats=stats)
    assert stats.rows_not_rtk == 15 and stats.rows_non_increasing == 1
    assert len(segs) == 2
    assert max(float(np.max(np.abs(s.heave_up_m))) for s in segs) < 0.3


def test_overlapping_sessions_keep_the_longer(tmp_path):
    wave = lambda t: 0.2 * np.sin(2 * np.pi * 0.15 * t)  # noqa: E731
    rows = usv_rows(1, T0_UNIX_S, 300.0, wave) + usv_rows(2, T0_UNIX_S + 10.0, 400.0, wave)
    rows += usv_rows(3, T0_UNIX_S + 1000.0, 200.0, wave)
    path = write_usv_csv(tmp_path / isd.USV_FILE, rows)
    stats = ImportStats()
    segs = isd.import_usv(path, min_hm0_m=0.0, stats=stats)
    assert stats.sessions_dropped_overlap == ["1"]
    assert [s.source.split(" lines")[0] for s in segs] == [f"{isd.USV_FILE} session 2", f"{isd.USV_FILE} session 3"]


def test_min_hm0_and_min_duration(tmp_path):
    calm = lambda t: 0.01 * np.sin(2 * np.pi * 0.3 * t)  # noqa: E731
    rough = lambda t: 0.2 * np.sin(2 * np.pi * 0.3 * t)  # noqa: E731
    rows = usv_rows(1, T0_UNIX_S, 400.0, calm) + usv_rows(2, T0_UNIX_S + 1000, 400.0, rough)
    rows += usv_rows(3, T0_UNIX_S + 2000, 100.0, rough)  # too short
    path = write_usv_csv(tmp_path / isd.USV_FILE, rows)
    stats = ImportStats()
    segs = isd.import_usv(path, stats=stats)  # default min Hm0 0.1 m
    assert [s.source.split(" lines")[0].split()[-1] for s in segs] == ["2"]
    assert stats.segments_dropped_low_hm0 == 1 and stats.segments_dropped_short == 1


def test_fast_motion_mask():
    fix_t = np.array([0.0, 60.0, 120.0, 180.0])
    east = np.array([0.0, 5.0, 500.0, 505.0])  # 8 m/s between fixes 1 and 2
    north = np.zeros(4)
    t = np.arange(0.0, 400.0, 1.0)
    mask = isd.fast_motion_mask(t, fix_t, east, north, max_speed_m_s=1.0, margin_s=30.0)
    assert np.array_equal(np.flatnonzero(mask), np.arange(30, 151))


def test_long_period_mask_flags_slow_motion_only():
    dt = 0.4
    t = np.arange(0.0, 1200.0, dt)
    wave = 0.2 * np.sin(2 * np.pi * 0.25 * t)
    slow = np.where((t > 500) & (t < 700), 0.8 * np.sin(2 * np.pi * t / 20.0), 0.0)
    mask = isd.long_period_mask(wave + slow, dt, 0.2, highpass_hz=0.04, lowpass_hz=1.0)
    assert mask[(t > 520) & (t < 680)].all()
    assert not mask[(t < 300) | (t > 900)].any()


# ---------------------------------------------------------------------------
# Malformed input
# ---------------------------------------------------------------------------


def test_missing_column_is_fatal(tmp_path):
    path = tmp_path / "bad_FLT.csv"
    path.write_text("millis,GPS_Epoch_Time(s),outx(mm),outy(mm)\n1,1700000000.0,0,0,I\n")
    with pytest.raises(DataImportError) as exc:
        isd.import_spotter(tmp_path)
    msg = str(exc.value)
    assert str(path) in msg and ":1:" in msg and "outz(mm)" in msg


def test_garbled_number_is_fatal_with_line(tmp_path):
    rows = usv_rows(1, T0_UNIX_S, 10.0, lambda t: 0.0 * t)
    rows[5] = (*rows[5][:3], "1.2.3")  # 6th data row = line 7
    path = write_usv_csv(tmp_path / isd.USV_FILE, rows)
    with pytest.raises(DataImportError, match="^" + re.escape(f"{path}:7: column 'alt_msl_m'")):
        isd.import_usv(path)


@pytest.mark.parametrize("value", ["nan", "inf", ""])
def test_non_finite_value_is_dropped_and_counted(tmp_path, value):
    rows = usv_rows(1, T0_UNIX_S, 400.0, lambda t: 0.2 * np.sin(2 * np.pi * 0.2 * t))
    rows[5] = (*rows[5][:3], value)  # line 7
    rows[1000] = (*rows[1000][:3], value)  # line 1002
    path = write_usv_csv(tmp_path / isd.USV_FILE, rows)
    stats = ImportStats()
    segs = isd.import_usv(path, min_hm0_m=0.0, stats=stats)
    assert stats.rows_bad_value == 2
    assert stats.bad_lines == [f"{path}:7", f"{path}:1002"]
    assert len(segs) == 2  # the row at 200 s split the session


def test_short_row_is_fatal_with_line(tmp_path):
    t = T0_UNIX_S + np.arange(10) * 0.4
    path = write_spotter_csv(tmp_path / "s_FLT.csv", t, np.zeros(10))
    lines = path.read_text().splitlines(keepends=True)
    lines[3] = "123,1700000001.20\n"
    path.write_text("".join(lines))
    with pytest.raises(DataImportError, match=re.escape(f"{path}:4: expected at least 5")):
        isd.import_spotter(tmp_path)


def test_empty_file_is_fatal(tmp_path):
    path = tmp_path / isd.USV_FILE
    path.write_text("")
    with pytest.raises(DataImportError, match=re.escape(f"{path}:1: empty file")):
        isd.import_usv(tmp_path)


# ---------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------


@st.composite
def segment_lists(draw):
    dt_s = draw(st.sampled_from([0.05, 0.2, 0.4, 1.0, 0.123]))
    n_seg = draw(st.integers(1, 4))
    t = draw(st.floats(1.4e9, 1.8e9))
    segs = []
    for _ in range(n_seg):
        n = draw(st.integers(2, 40))
        heave = draw(st.lists(st.floats(-5.0, 5.0), min_size=n, max_size=n))
        times = t + np.arange(n) * dt_s
        segs.append(Segment(times, np.array(heave), "h"))
        t = times[-1] + draw(st.floats(4.0, 1e4)) * dt_s
    return segs


@settings(max_examples=60, deadline=None)
@given(segment_lists())
def test_write_read_round_trip(segs):
    with tempfile.TemporaryDirectory() as d:
        out = isd.write_record_csv(Path(d) / "r.csv", segs)
        t, z = read_record(out)
        assert os.listdir(d) == ["r.csv"]
    t_unix = np.concatenate([s.time_s for s in segs])
    z_exp = np.concatenate([s.heave_up_m for s in segs])
    assert t.size == t_unix.size
    assert np.all(np.diff(t) > 0)
    assert t[0] == 0.0
    np.testing.assert_allclose(t, t_unix - t_unix[0], rtol=0, atol=0.5e-3 + 1e-6)
    np.testing.assert_allclose(z, z_exp, rtol=0, atol=0.5e-4 + 1e-9)
    assert [p.size for p in loader_split(t)] == [s.time_s.size for s in segs]


def test_writer_rejects_records_the_loader_would_misread(tmp_path):
    a = Segment(T0_UNIX_S + np.arange(10) * 0.2, np.zeros(10))
    close = Segment(a.end_s + 0.5 + np.arange(10) * 0.2, np.zeros(10))  # 2.5x gap
    overlapping = Segment(a.start_s + 1.0 + np.arange(10) * 0.2, np.zeros(10))
    for bad in ([a, close], [a, overlapping], []):
        with pytest.raises(ValueError):
            isd.write_record_csv(tmp_path / "r.csv", bad)
    with pytest.raises(ValueError):
        isd.write_record_csv(tmp_path / "r.csv", [Segment([0.0, 1.0], [0.0, np.nan])])
    assert list(tmp_path.iterdir()) == []


def test_enforce_segment_gaps_trims_and_resolves_overlap():
    a = Segment(T0_UNIX_S + np.arange(100) * 0.2, np.zeros(100), "a")
    b = Segment(a.end_s + 0.4 + np.arange(100) * 0.2, np.zeros(100), "b")  # 2x gap
    c = Segment(a.start_s + np.arange(20) * 0.2, np.zeros(20), "c")  # inside a
    stats = ImportStats()
    out = isd.enforce_segment_gaps([b, c, a], stats=stats)
    assert [s.source for s in out] == ["a", "b"]
    assert out[1].start_s - out[0].end_s > isd.SAFE_GAP_FACTOR * 0.2
    assert stats.segments_dropped_overlap == 1 and stats.samples_trimmed_for_gaps > 0
    isd.record_arrays(out)  # the result is writable


def test_write_is_atomic_on_failure(tmp_path, monkeypatch):
    out = tmp_path / "r.csv"
    out.write_text("old\n")
    seg = Segment(T0_UNIX_S + np.arange(5) * 0.2, np.zeros(5))

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(isd.np, "savetxt", boom)
    with pytest.raises(OSError):
        isd.write_record_csv(out, [seg])
    assert out.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------


def test_default_src_is_shared_data_next_to_repo():
    repo_root = Path(isd.__file__).resolve().parent.parent
    assert isd.DEFAULT_SRC_DIR == repo_root.parent / "shared" / "data" / "ship_motion"


def test_cli_writes_atomically(tmp_path, capsys):
    src = tmp_path / "src"
    (src / isd.USV_SUBDIR).mkdir(parents=True)
    wave = lambda t: 0.3 * np.sin(2 * np.pi * 0.2 * t)  # noqa: E731
    write_usv_csv(
        src / isd.USV_SUBDIR / isd.USV_FILE,
        usv_rows(1, T0_UNIX_S, 300.0, wave) + usv_rows(2, T0_UNIX_S + 900, 300, wave),
    )
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "usv.csv"
    assert isd.main(["usv", "--src", str(src), "--out", str(out), "--min-hm0", "0.2"]) == 0
    assert [p.name for p in out_dir.iterdir()] == ["usv.csv"]
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask  # not mkstemp's 0600
    t, z = read_record(out)
    assert len(loader_split(t)) == 2
    text = capsys.readouterr().out
    assert "seg   1" in text and "seg   2" in text and "Hm0" in text and "Tp" in text
    assert "usv: total 2 segments" in text


def test_cli_reports_malformed_input(tmp_path, capsys):
    (tmp_path / isd.USV_FILE).write_text("session,t_unix_utc_s\n1,2\n")
    rc = isd.main(["usv", "--src", str(tmp_path), "--out", str(tmp_path / "o.csv")])
    assert rc == 2
    assert "missing required column" in capsys.readouterr().err
    assert not (tmp_path / "o.csv").exists()


def test_cli_rejects_bad_filter_options(tmp_path):
    with pytest.raises(SystemExit):
        isd.main(["usv", "--out", str(tmp_path / "o.csv"), "--lowpass-hz", "0.01"])


@needs_data
def test_cli_all_on_real_data(tmp_path, capsys):
    assert isd.main(["all", "--out-dir", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spotter.csv", "usv.csv"]
    for name in ("spotter.csv", "usv.csv"):
        t, z = read_record(tmp_path / name)
        assert np.all(np.diff(t) > 0) and np.all(np.isfinite(z))
    text = capsys.readouterr().out
    assert "spotter: total" in text and "usv: total" in text
