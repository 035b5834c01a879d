"""Import measured platform-motion data into the recorded-motion CSV format.

This module owns the conversion of the two measured heave datasets in
``shared/data/ship_motion/`` (see the ``README.md`` and ``*/SOURCE.md`` there)
into this project's recorded-motion CSV: a header row ``time_s,heave_m`` and one
row per sample, ``time_s`` strictly increasing seconds from the first kept
sample (real gaps between segments are kept), ``heave_m`` up-positive metres.
Only heave is written: the buoy's horizontal axes have an unknown orientation
and the USV log has no attitude.

Datasets
--------
``spotter``: Sofar Spotter wave-buoy displacement logs (``spotter_pnnl/*_FLT.csv``,
2.5 Hz). Heave is ``outz(mm) / 1000``, time is ``GPS_Epoch_Time(s)``. Rows with a
non-blank flag (``I`` = filter start-up, ``V`` = undocumented) are dropped. The
first ``SPOTTER_SETTLE_S`` (120 s) of every *recording run* is dropped: of each
file, and also after every gap in the raw log, because the logger restarts its
displacement filter there (each such gap is followed by a fresh block of ``I``
rows). Raw samples with ``|outz| > SPOTTER_MAX_ABS_HEAVE_M`` (3 m, the limit the
upstream PNNL pipeline applies) are treated as bad rows. All files go into one
record in time order; they are years apart, so they are separate segments.

``usv``: RTK-GNSS antenna altitude of a small USV (``usv_qixing_rtk/
usv_rtk_5hz_parsed.csv``, 5 Hz). Heave is ``alt_msl_m``; only RTK-fixed rows
(``gga_fix_quality == 4``) are kept (session 21 starts with non-RTK rows that jump
by tens of metres). Each session is its own segment; where sessions overlap in
time (1/2 and 19/20 are the same log twice), only the longer one is kept.

Processing (both datasets)
--------------------------
1. Parse with the :mod:`csv` module. A missing required column, a row with too
   few fields, or text that is not a number in a used column is fatal:
   :class:`DataImportError` with ``path:LINE: what is wrong``. A *missing* or
   *non-finite* value (empty field, ``nan``, ``inf``) in a used column only makes
   that row bad: it is dropped and counted in :class:`ImportStats`.
2. Split into contiguous segments: wherever a row was dropped, or the sample
   interval is outside ``(0, GAP_SPLIT_FACTOR * nominal]`` (1.5x). Duplicate or
   non-increasing timestamps are dropped (so they split too).
3. Per segment: remove the linear trend, then a zero-phase Butterworth band
   (``sosfiltfilt``, order ``FILTER_ORDER`` each side):
   * high-pass ``highpass_hz`` = 0.04 Hz (25 s) removes tide and slow drift
     (of the buoy's GPS-velocity integration and of the USV's RTK altitude),
     while passing the longest swell seen here (Tp ~ 10 s) with < 0.1 % loss;
   * low-pass ``lowpass_hz`` = 1.0 Hz removes the differentiated-GNSS noise
     floor; pad motion of a vessel has little energy above 1 Hz, and the
     2-2.5 s chop in the USV data (0.4-0.5 Hz) survives.
   Then ``EDGE_TRIM_S`` (30 s) of filter edge transient is cut from both ends (the
   high-pass transient decays to ~2.5 % of the heave std there; 10 s left ~18 %).
4. Drop segments shorter than ``min_duration_s`` (120 s) after trimming, and
   segments whose Hm0 = 4 * std(heave) is below ``min_hm0_m`` (default 0.1 m for
   the USV, whose calm sessions are RTK noise of Hm0 ~0.05-0.08 m; 0 for the buoy).

Quality screens (Spotter by default; found by inspecting the data)
------------------------------------------------------------------
Not all of the Spotter logs are a buoy riding waves. The ``_LOC`` tracks and the
spectra show: the 2025 Sequim file starts ~45 min at the pier, then the buoy is
carried out by boat (7-14 m/s between fixes), repositioned twice, and carried
back; the whole 2021 Sequim file and 11:37-14:50 UTC of 2021-09-04 in the Clallam
file are handling (bursts of 0.5-1.5 m std, spectral peak 17-25 s, and spikes up
to 10 m). Two screens remove such stretches before segmenting, like bad rows:

* buoy speed (``max_speed_m_s`` = 1.0 m/s): where consecutive ``_LOC`` fixes
  (about 1/min) imply a faster motion than a moored or drifting buoy makes here
  (<= 0.6 m/s), samples from ``SPOTTER_SPEED_MARGIN_S`` before the first fix to
  that long after the second are dropped. Skipped if there is no ``_LOC`` file.
* long-period energy (``max_long_period_fraction`` = 0.2): in a centred
  ``QUALITY_WINDOW_S`` (180 s) window, the share of the band-passed variance at
  periods between ``LONG_PERIOD_S`` (14 s) and 1/highpass_hz (25 s). Waves at these
  fetch-limited sites give < 0.15 (the Clallam swell included); handling, the
  pier and the boat deck give 0.3-0.8. Every sample of a window above the limit
  is dropped. It is off for the USV (its sessions are clean and its calm ones
  are removed by ``min_hm0_m``); pass 1 (or ``None``) to disable it.

Gaps and the loader
-------------------
The record loader splits a record wherever consecutive samples are more than
3x the median sample interval apart. The importer guarantees that every
discontinuity (real gap, dropped row, session boundary) is such a gap: it splits
itself at 1.5x the nominal interval, and the 30 s edge trim then opens every
split to at least 60 s (150x the interval for the buoy, 300x for the USV). As a
final safety net, :func:`enforce_segment_gaps` trims the start of any segment
that would still lie closer than ``SAFE_GAP_FACTOR`` (4x) median intervals to its
predecessor, and overlapping segments are resolved by keeping the longer one.
:func:`write_record_csv` refuses to write a record that violates these rules.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from scipy import signal

# ---------------------------------------------------------------------------
# Constants
# ---------------------------------------------------------------------------

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SRC_DIR = REPO_ROOT.parent / "shared" / "data" / "ship_motion"

DEFAULT_HIGHPASS_HZ = 0.04
DEFAULT_LOWPASS_HZ = 1.0
DEFAULT_MIN_DURATION_S = 120.0
DEFAULT_MIN_HM0_SPOTTER_M = 0.0
DEFAULT_MIN_HM0_USV_M = 0.1

FILTER_ORDER = 4  # per side; sosfiltfilt applies it twice (zero phase)
EDGE_TRIM_S = 30.0  # filter edge transient cut from both ends of a segment
FILTER_PAD_S = 1.0 / DEFAULT_HIGHPASS_HZ  # odd-extension length at each end
GAP_SPLIT_FACTOR = 1.5  # split where dt > 1.5 * nominal interval
LOADER_GAP_FACTOR = 3.0  # the loader splits where dt > 3 * median interval
SAFE_GAP_FACTOR = 4.0  # what the importer guarantees between segments
WELCH_WINDOW_S = 256.0  # Welch segment length for the Tp estimate

# Long-period screen (see module docstring, "Quality screens").
LONG_PERIOD_S = 14.0  # periods above this (up to 1/highpass_hz) count as "long"
QUALITY_WINDOW_S = 180.0  # centred window of the long-period variance fraction
DEFAULT_MAX_LONG_PERIOD_FRACTION_SPOTTER = 0.2
DEFAULT_MAX_LONG_PERIOD_FRACTION_USV: float | None = None  # off

TIME_FORMAT = "%.3f"
HEAVE_FORMAT = "%.4f"
TIME_DECIMALS = 3
HEAVE_DECIMALS = 4
RECORD_HEADER = ("time_s", "heave_m")

SPOTTER_SUBDIR = "spotter_pnnl"
SPOTTER_FILE_SUFFIX = "_flt.csv"  # compared case-insensitively
SPOTTER_DT_S = 0.4
SPOTTER_TIME_COL = "GPS_Epoch_Time(s)"
SPOTTER_Z_COL = "outz(mm)"
SPOTTER_FLAG_INDEX = 5  # the 6th, unnamed column: blank, I or V
SPOTTER_MM_PER_M = 1000.0
SPOTTER_SETTLE_S = 120.0
SPOTTER_MAX_ABS_HEAVE_M = 3.0
SPOTTER_LOC_COLUMNS = ("GPS_Epoch_Time(s)", "lat(deg)", "lat(min*1e5)", "long(deg)", "long(min*1e5)")
SPOTTER_LOC_MIN_SCALE = 1e5  # LOC minutes are stored as minutes * 1e5
SPOTTER_MAX_SPEED_M_S = 1.0  # faster than this between GPS fixes: carried / towed
SPOTTER_SPEED_MARGIN_S = 60.0  # also drop this long before and after such a fix pair
EARTH_RADIUS_M = 6_371_000.0

USV_SUBDIR = "usv_qixing_rtk"
USV_FILE = "usv_rtk_5hz_parsed.csv"
USV_DT_S = 0.2
USV_SESSION_COL = "session"
USV_TIME_COL = "t_unix_utc_s"
USV_FIX_COL = "gga_fix_quality"
USV_ALT_COL = "alt_msl_m"
USV_RTK_FIXED = 4

MAX_BAD_LINES_KEPT = 20  # line numbers of bad rows remembered in the stats


class DataImportError(ValueError):
    """Malformed input; the message reads ``path:LINE: what is wrong``."""


# ---------------------------------------------------------------------------
# Data types
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Segment:
    """One contiguous, uniformly sampled stretch of conditioned heave."""

    time_s: np.ndarray  # unix seconds, strictly increasing
    heave_up_m: np.ndarray  # metres, up-positive
    source: str = ""

    def __post_init__(self) -> None:
        t = np.array(self.time_s, dtype=float)
        z = np.array(self.heave_up_m, dtype=float)
        if t.ndim != 1 or t.shape != z.shape or t.size == 0:
            raise ValueError(f"Segment needs equal-length non-empty 1-D arrays, got {t.shape} and {z.shape}")
        t.setflags(write=False)
        z.setflags(write=False)
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "heave_up_m", z)

    @property
    def start_s(self) -> float:
        return float(self.time_s[0])

    @property
    def end_s(self) -> float:
        return float(self.time_s[-1])

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def dt_s(self) -> float:
        """Median sample interval (nan for a single sample)."""
        return float(np.median(np.diff(self.time_s))) if self.time_s.size > 1 else math.nan

    @property
    def hm0_m(self) -> float:
        return hm0_m(self.heave_up_m)


@dataclass
class ImportStats:
    """Counters of what the import kept and dropped (filled in by the importers)."""

    files: int = 0
    rows_read: int = 0
    rows_flagged: int = 0
    rows_bad_value: int = 0
    rows_out_of_range: int = 0
    rows_not_rtk: int = 0
    rows_non_increasing: int = 0
    rows_settling: int = 0
    rows_long_period: int = 0
    rows_carried: int = 0
    files_without_loc: list[str] = field(default_factory=list)
    sessions_dropped_overlap: list[str] = field(default_factory=list)
    segments_dropped_short: int = 0
    segments_dropped_low_hm0: int = 0
    segments_dropped_overlap: int = 0
    samples_trimmed_for_gaps: int = 0
    bad_lines: list[str] = field(default_factory=list)  # "path:LINE", first few only

    def note_bad_lines(self, name: str, lines: Iterable[int]) -> None:
        for line in lines:
            if len(self.bad_lines) >= MAX_BAD_LINES_KEPT:
                return
            self.bad_lines.append(f"{name}:{int(line)}")

    def summary_lines(self) -> list[str]:
        out = [
            f"rows read {self.rows_read} from {self.files} file(s); dropped: "
            f"flagged {self.rows_flagged}, bad/non-finite value {self.rows_bad_value}, "
            f"out of range {self.rows_out_of_range}, not RTK-fixed {self.rows_not_rtk}, "
            f"non-increasing time {self.rows_non_increasing}, settling {self.rows_settling}, "
            f"long-period screen {self.rows_long_period}, buoy moving fast {self.rows_carried}",
            f"segments dropped: short {self.segments_dropped_short}, "
            f"low Hm0 {self.segments_dropped_low_hm0}, overlap {self.segments_dropped_overlap}; "
            f"samples trimmed for gaps {self.samples_trimmed_for_gaps}",
        ]
        if self.sessions_dropped_overlap:
            out.append("sessions dropped (overlap): " + ", ".join(self.sessions_dropped_overlap))
        if self.files_without_loc:
            out.append("no LOC file (speed screen skipped): " + ", ".join(self.files_without_loc))
        if self.bad_lines:
            out.append("bad rows at: " + ", ".join(self.bad_lines))
        return out


@dataclass(frozen=True)
class Table:
    """Parsed numeric columns of one CSV file (pure data, no processing)."""

    name: str
    line: np.ndarray  # physical line number of each row (1-based, header = 1)
    columns: dict[str, np.ndarray]  # float arrays; nan where the field was missing
    text_columns: dict[str, list[str]]


@dataclass(frozen=True)
class SegmentSummary:
    start_unix_s: float
    duration_s: float
    n_samples: int
    hm0_m: float
    tp_s: float
    source: str

    def line(self, index: int) -> str:
        start = datetime.fromtimestamp(self.start_unix_s, tz=UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        tp = f"{self.tp_s:6.2f} s" if math.isfinite(self.tp_s) else "     - s"
        return (
            f"  seg {index:3d}  {start}  dur {self.duration_s:8.1f} s  "
            f"Hm0 {self.hm0_m:6.3f} m  Tp {tp}  n {self.n_samples:6d}  [{self.source}]"
        )


# ---------------------------------------------------------------------------
# Parsing (pure: text lines in, arrays out)
# ---------------------------------------------------------------------------


def _parse_float(text: str, name: str, line: int, column: str) -> float:
    """Parse one number; '' -> nan (missing), garbage -> DataImportError."""
    s = text.strip()
    if not s:
        return math.nan
    try:
        return float(s)
    except ValueError:
        raise DataImportError(f"{name}:{line}: column {column!r}: {text!r} is not a number") from None


def parse_csv_table(
    lines: Iterable[str],
    name: str,
    numeric_columns: Sequence[str],
    text_columns: Sequence[tuple[str, int]] = (),
) -> Table:
    """Parse CSV text with a header row into numeric arrays.

    ``numeric_columns`` are looked up by (whitespace-stripped) header name and are
    required. ``text_columns`` are ``(key, index)`` pairs read by position (for the
    Spotter's unnamed flag column); a row too short for them gives ''.
    """
    reader = csv.reader(lines)
    try:
        header = next(reader)
    except StopIteration:
        raise DataImportError(f"{name}:1: empty file, expected a header row") from None
    except csv.Error as exc:
        raise DataImportError(f"{name}:{reader.line_num}: {exc}") from None
    names = [h.strip().lstrip("\ufeff") for h in header]
    missing = [c for c in numeric_columns if c not in names]
    if missing:
        raise DataImportError(
            f"{name}:{reader.line_num}: missing required column(s) "
            f"{', '.join(repr(c) for c in missing)} (header has {names})"
        )
    index = {c: names.index(c) for c in numeric_columns}
    n_needed = max(index.values()) + 1
    values: dict[str, list[float]] = {c: [] for c in numeric_columns}
    texts: dict[str, list[str]] = {k: [] for k, _ in text_columns}
    line_numbers: list[int] = []
    try:
        for row in reader:
            line = reader.line_num
            if not row or (len(row) == 1 and not row[0].strip()):
                continue  # blank line
            if len(row) < n_needed:
                raise DataImportError(f"{name}:{line}: expected at least {n_needed} fields, got {len(row)}")
            for c, i in index.items():
                values[c].append(_parse_float(row[i], name, line, c))
            for k, i in text_columns:
                texts[k].append(row[i].strip() if i < len(row) else "")
            line_numbers.append(line)
    except csv.Error as exc:
        raise DataImportError(f"{name}:{reader.line_num}: {exc}") from None
    return Table(
        name=name,
        line=np.asarray(line_numbers, dtype=np.int64),
        columns={c: np.asarray(v, dtype=float) for c, v in values.items()},
        text_columns=texts,
    )


def read_table(path: str | os.PathLike, parse: Callable[[Iterable[str], str], Table]) -> Table:
    """Open ``path`` (any line ending, optional BOM) and run ``parse(lines, name)`` on it."""
    with open(path, newline="", encoding="utf-8-sig") as fh:
        return parse(fh, str(path))


# ---------------------------------------------------------------------------
# Segmenting and conditioning (pure)
# ---------------------------------------------------------------------------


def non_increasing_mask(time_s: np.ndarray) -> np.ndarray:
    """True for samples whose time is not after the previous sample's."""
    bad = np.zeros(time_s.shape, dtype=bool)
    bad[1:] = ~(np.diff(time_s) > 0)
    return bad


def settling_mask(time_s: np.ndarray, nominal_dt_s: float, settle_s: float) -> np.ndarray:
    """True for samples within ``settle_s`` of the start of a recording run.

    A run starts at the first sample and after every interval that is not in
    ``(0, GAP_SPLIT_FACTOR * nominal_dt_s]`` (a logger gap / restart).
    """
    n = time_s.size
    mask = np.zeros(n, dtype=bool)
    if n == 0 or settle_s <= 0:
        return mask
    dt = np.diff(time_s)
    restart = np.flatnonzero(~((dt > 0) & (dt <= GAP_SPLIT_FACTOR * nominal_dt_s))) + 1
    starts = np.concatenate(([0], restart))
    stops = np.concatenate((restart, [n]))
    for a, b in zip(starts, stops, strict=True):
        mask[a:b] = time_s[a:b] < time_s[a] + settle_s
    return mask


def contiguous_runs(time_s: np.ndarray, keep: np.ndarray, nominal_dt_s: float) -> list[tuple[int, int]]:
    """``[start, stop)`` index ranges of kept samples that are evenly spaced.

    A run ends at every dropped sample and wherever the interval between two kept
    neighbours is not in ``(0, GAP_SPLIT_FACTOR * nominal_dt_s]``.
    """
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        return []
    dt = np.diff(time_s[idx])
    brk = (np.diff(idx) != 1) | ~((dt > 0) & (dt <= GAP_SPLIT_FACTOR * nominal_dt_s))
    cut = np.flatnonzero(brk) + 1
    starts = np.concatenate(([0], cut))
    stops = np.concatenate((cut, [idx.size]))
    return [(int(idx[a]), int(idx[b - 1]) + 1) for a, b in zip(starts, stops, strict=True)]


def hm0_m(heave_m: np.ndarray) -> float:
    """Significant wave height from the variance, Hm0 = 4 * std."""
    return 4.0 * float(np.std(heave_m))


def design_band_sos(dt_s: float, highpass_hz: float, lowpass_hz: float | None) -> np.ndarray:
    """Second-order sections of the high-pass (+ low-pass unless at/above Nyquist)."""
    fs_hz = 1.0 / dt_s
    nyquist_hz = 0.5 * fs_hz
    if not 0 < highpass_hz < nyquist_hz:
        raise ValueError(f"highpass_hz={highpass_hz} must be in (0, {nyquist_hz}) Hz")
    sos = [signal.butter(FILTER_ORDER, highpass_hz, btype="highpass", fs=fs_hz, output="sos")]
    if lowpass_hz is not None and lowpass_hz > 0 and lowpass_hz < 0.99 * nyquist_hz:
        if lowpass_hz <= highpass_hz:
            raise ValueError(f"lowpass_hz={lowpass_hz} must exceed highpass_hz={highpass_hz}")
        sos.append(signal.butter(FILTER_ORDER, lowpass_hz, btype="lowpass", fs=fs_hz, output="sos"))
    return np.vstack(sos)


def filter_heave(heave_m: np.ndarray, dt_s: float, highpass_hz: float, lowpass_hz: float | None) -> np.ndarray:
    """Zero-phase band filter of an evenly sampled heave series (linear trend removed first)."""
    x = signal.detrend(np.asarray(heave_m, dtype=float), type="linear")
    sos = design_band_sos(dt_s, highpass_hz, lowpass_hz)
    padlen = min(x.size - 1, int(round(FILTER_PAD_S / dt_s)))
    return signal.sosfiltfilt(sos, x, padtype="odd", padlen=padlen)


def centred_mean(x: np.ndarray, window_n: int) -> np.ndarray:
    """Mean over a centred window of ``window_n`` samples (shrinking at the ends)."""
    half = max(window_n // 2, 0)
    c = np.concatenate(([0.0], np.cumsum(x, dtype=float)))
    i = np.arange(x.size)
    lo = np.maximum(i - half, 0)
    hi = np.minimum(i + half + 1, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def long_period_fraction(
    heave_m: np.ndarray,
    dt_s: float,
    *,
    highpass_hz: float,
    lowpass_hz: float | None,
    long_period_s: float = LONG_PERIOD_S,
    window_s: float = QUALITY_WINDOW_S,
) -> np.ndarray:
    """Per sample: share of the band-passed variance, in a centred window, that lies
    at periods between ``long_period_s`` and ``1 / highpass_hz``."""
    x = filter_heave(heave_m, dt_s, highpass_hz, lowpass_hz)
    split_hz = 1.0 / long_period_s
    if split_hz <= highpass_hz:
        return np.zeros_like(x)
    sos = signal.butter(FILTER_ORDER, split_hz, btype="lowpass", fs=1.0 / dt_s, output="sos")
    padlen = min(x.size - 1, int(round(FILTER_PAD_S / dt_s)))
    slow = signal.sosfiltfilt(sos, x, padtype="odd", padlen=padlen)
    n = max(int(round(window_s / dt_s)), 1)
    var_all = centred_mean(x * x, n)
    var_slow = centred_mean(slow * slow, n)
    return np.divide(var_slow, var_all, out=np.zeros_like(x), where=var_all > 0)


def long_period_mask(
    heave_m: np.ndarray,
    dt_s: float,
    max_fraction: float,
    *,
    highpass_hz: float,
    lowpass_hz: float | None,
    long_period_s: float = LONG_PERIOD_S,
    window_s: float = QUALITY_WINDOW_S,
) -> np.ndarray:
    """True for samples in any window whose long-period fraction exceeds ``max_fraction``
    (the handling / carried-on-a-boat signature; see module docstring)."""
    frac = long_period_fraction(
        heave_m, dt_s, highpass_hz=highpass_hz, lowpass_hz=lowpass_hz, long_period_s=long_period_s, window_s=window_s
    )
    bad = frac > max_fraction
    if not bad.any():
        return bad
    n = max(int(round(window_s / dt_s)), 1)
    return centred_mean(bad.astype(float), n) > 0


def condition_segment(
    time_s: np.ndarray,
    heave_m: np.ndarray,
    *,
    source: str,
    highpass_hz: float,
    lowpass_hz: float | None,
    min_duration_s: float,
    min_hm0_m: float,
    edge_trim_s: float = EDGE_TRIM_S,
    stats: ImportStats | None = None,
) -> Segment | None:
    """Filter one contiguous run, trim its edges, and apply the keep criteria."""
    stats = stats if stats is not None else ImportStats()
    t = np.asarray(time_s, dtype=float)
    if t.size < 2 or (t[-1] - t[0]) - 2 * edge_trim_s < min_duration_s:
        stats.segments_dropped_short += 1
        return None
    dt_s = float(np.median(np.diff(t)))
    z = filter_heave(heave_m, dt_s, highpass_hz, lowpass_hz)
    inner = (t >= t[0] + edge_trim_s) & (t <= t[-1] - edge_trim_s)
    t, z = t[inner], z[inner]
    if t.size < 2 or t[-1] - t[0] < min_duration_s:
        stats.segments_dropped_short += 1
        return None
    if hm0_m(z) < min_hm0_m:
        stats.segments_dropped_low_hm0 += 1
        return None
    return Segment(time_s=t, heave_up_m=z, source=source)


def drop_overlapping(intervals: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of intervals to keep so that none overlap; longer ones win.

    Greedy by duration (ties: earlier start, then input order). The returned
    indices are sorted by start time.
    """
    order = sorted(range(len(intervals)), key=lambda i: (-(intervals[i][1] - intervals[i][0]), intervals[i][0], i))
    kept: list[int] = []
    for i in order:
        a, b = intervals[i]
        if all(b < intervals[k][0] or a > intervals[k][1] for k in kept):
            kept.append(i)
    return sorted(kept, key=lambda i: (intervals[i][0], i))


def record_median_dt_s(segments: Sequence[Segment]) -> float:
    """Median sample interval of the record as the loader sees it (incl. gaps)."""
    t = np.concatenate([s.time_s for s in sorted(segments, key=lambda s: s.start_s)])
    return float(np.median(np.diff(t))) if t.size > 1 else math.nan


def enforce_segment_gaps(
    segments: Sequence[Segment],
    *,
    min_duration_s: float = 0.0,
    gap_factor: float = SAFE_GAP_FACTOR,
    stats: ImportStats | None = None,
) -> list[Segment]:
    """Sort segments, drop overlaps (longer wins) and open every gap to > gap_factor * median dt.

    A segment that starts too close to its predecessor loses its first samples;
    one that becomes shorter than ``min_duration_s`` is dropped.
    """
    stats = stats if stats is not None else ImportStats()
    segs = list(segments)
    keep = drop_overlapping([(s.start_s, s.end_s) for s in segs])
    stats.segments_dropped_overlap += len(segs) - len(keep)
    segs = [segs[i] for i in keep]
    if len(segs) < 2:
        return segs
    min_gap_s = gap_factor * record_median_dt_s(segs)
    out = [segs[0]]
    for seg in segs[1:]:
        first_ok = out[-1].end_s + min_gap_s
        if seg.start_s <= first_ok:
            sel = seg.time_s > first_ok
            stats.samples_trimmed_for_gaps += int(np.count_nonzero(~sel))
            if np.count_nonzero(sel) < 2 or np.ptp(seg.time_s[sel]) < min_duration_s:
                stats.segments_dropped_short += 1
                continue
            seg = Segment(seg.time_s[sel], seg.heave_up_m[sel], seg.source)
        out.append(seg)
    return out


def _runs_to_segments(
    table_name: str,
    time_s: np.ndarray,
    heave_m: np.ndarray,
    line: np.ndarray,
    keep: np.ndarray,
    nominal_dt_s: float,
    label: str,
    *,
    highpass_hz: float,
    lowpass_hz: float | None,
    min_duration_s: float,
    min_hm0_m: float,
    max_long_period_fraction: float | None,
    stats: ImportStats,
) -> list[Segment]:
    """Split into contiguous runs, apply the long-period screen, condition each piece."""
    keep = keep.copy()
    runs = contiguous_runs(time_s, keep, nominal_dt_s)
    if max_long_period_fraction is not None and max_long_period_fraction < 1.0:
        min_run_s = min_duration_s + 2 * EDGE_TRIM_S
        for a, b in runs:
            if time_s[b - 1] - time_s[a] < min_run_s:
                continue  # will be dropped as short anyway
            dt_s = float(np.median(np.diff(time_s[a:b])))
            bad = long_period_mask(
                heave_m[a:b], dt_s, max_long_period_fraction, highpass_hz=highpass_hz, lowpass_hz=lowpass_hz
            )
            stats.rows_long_period += int(np.count_nonzero(bad))
            keep[a:b] &= ~bad
        runs = contiguous_runs(time_s, keep, nominal_dt_s)
    segs = []
    base = Path(table_name).name
    for a, b in runs:
        seg = condition_segment(
            time_s[a:b],
            heave_m[a:b],
            source=f"{base}{label} lines {line[a]}-{line[b - 1]}",
            highpass_hz=highpass_hz,
            lowpass_hz=lowpass_hz,
            min_duration_s=min_duration_s,
            min_hm0_m=min_hm0_m,
            stats=stats,
        )
        if seg is not None:
            segs.append(seg)
    return segs


# ---------------------------------------------------------------------------
# Spotter
# ---------------------------------------------------------------------------


def parse_spotter(lines: Iterable[str], name: str) -> Table:
    """Parse a Spotter ``*_FLT.csv`` (flag = 6th, unnamed column; blank, I or V)."""
    return parse_csv_table(lines, name, (SPOTTER_TIME_COL, SPOTTER_Z_COL), (("flag", SPOTTER_FLAG_INDEX),))


def parse_spotter_loc(lines: Iterable[str], name: str) -> Table:
    """Parse a Spotter ``*_LOC.csv`` (GPS fixes about once a minute)."""
    return parse_csv_table(lines, name, SPOTTER_LOC_COLUMNS)


def loc_track(table: Table) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(time_s, east_m, north_m)`` of the valid fixes, local tangent plane.

    Coordinates are ``degrees + minutes / 60`` with the minutes' sign taken from the
    degrees (``-123, 277897`` is 123 deg 2.77897 min W).
    """
    t, lat_d, lat_m, lon_d, lon_m = (table.columns[c] for c in SPOTTER_LOC_COLUMNS)
    ok = np.isfinite(t) & np.isfinite(lat_d) & np.isfinite(lat_m)
    ok &= np.isfinite(lon_d) & np.isfinite(lon_m)
    t, lat_d, lat_m, lon_d, lon_m = (a[ok] for a in (t, lat_d, lat_m, lon_d, lon_m))
    lat = lat_d + np.copysign(lat_m / SPOTTER_LOC_MIN_SCALE / 60.0, lat_d)
    lon = lon_d + np.copysign(lon_m / SPOTTER_LOC_MIN_SCALE / 60.0, lon_d)
    if t.size == 0:
        return t, t, t
    incr = ~non_increasing_mask(t)
    t, lat, lon = t[incr], lat[incr], lon[incr]
    lat0 = math.radians(float(lat[0]))
    north = np.radians(lat - lat[0]) * EARTH_RADIUS_M
    east = np.radians(lon - lon[0]) * EARTH_RADIUS_M * math.cos(lat0)
    return t, east, north


def fast_motion_mask(
    time_s: np.ndarray,
    fix_time_s: np.ndarray,
    east_m: np.ndarray,
    north_m: np.ndarray,
    max_speed_m_s: float,
    margin_s: float = SPOTTER_SPEED_MARGIN_S,
) -> np.ndarray:
    """True for samples within ``margin_s`` of a pair of GPS fixes between which the
    buoy moved faster than ``max_speed_m_s`` (it was on or behind a boat)."""
    mask = np.zeros(time_s.shape, dtype=bool)
    if fix_time_s.size < 2:
        return mask
    speed = np.hypot(np.diff(east_m), np.diff(north_m)) / np.diff(fix_time_s)
    for k in np.flatnonzero(speed > max_speed_m_s):
        mask |= (time_s >= fix_time_s[k] - margin_s) & (time_s <= fix_time_s[k + 1] + margin_s)
    return mask


def spotter_segments(
    table: Table,
    *,
    highpass_hz: float = DEFAULT_HIGHPASS_HZ,
    lowpass_hz: float | None = DEFAULT_LOWPASS_HZ,
    min_duration_s: float = DEFAULT_MIN_DURATION_S,
    min_hm0_m: float = DEFAULT_MIN_HM0_SPOTTER_M,
    settle_s: float = SPOTTER_SETTLE_S,
    max_abs_heave_m: float = SPOTTER_MAX_ABS_HEAVE_M,
    max_long_period_fraction: float | None = DEFAULT_MAX_LONG_PERIOD_FRACTION_SPOTTER,
    loc: Table | None = None,
    max_speed_m_s: float | None = SPOTTER_MAX_SPEED_M_S,
    stats: ImportStats | None = None,
) -> list[Segment]:
    """Conditioned segments of one parsed Spotter file (pure).

    ``loc`` is the matching parsed ``*_LOC.csv``; without it (or with
    ``max_speed_m_s=None``) the buoy-speed screen is skipped.
    """
    stats = stats if stats is not None else ImportStats()
    t = table.columns[SPOTTER_TIME_COL]
    z = table.columns[SPOTTER_Z_COL] / SPOTTER_MM_PER_M
    flag = np.asarray(table.text_columns["flag"], dtype=object) != ""
    n = t.size
    stats.rows_read += n
    # Rows without a usable time cannot be placed at all; the rest of the logic
    # (restarts, settling) works on the rows that have one.
    t_ok = np.isfinite(t)
    bad_value = ~t_ok | ~np.isfinite(z)
    timed = np.flatnonzero(t_ok)
    nonincr = np.zeros(n, dtype=bool)
    nonincr[timed] = non_increasing_mask(t[timed])
    settling = np.zeros(n, dtype=bool)
    settling[timed] = settling_mask(t[timed], SPOTTER_DT_S, settle_s)
    out_of_range = ~bad_value & (np.abs(z) > max_abs_heave_m)
    carried = np.zeros(n, dtype=bool)
    if loc is not None and max_speed_m_s is not None:
        carried[timed] = fast_motion_mask(t[timed], *loc_track(loc), max_speed_m_s)
    # Count each dropped row once, under the first reason that applies.
    drops = [
        ("rows_bad_value", bad_value),
        ("rows_non_increasing", nonincr),
        ("rows_flagged", flag),
        ("rows_settling", settling),
        ("rows_out_of_range", out_of_range),
        ("rows_carried", carried),
    ]
    dropped = np.zeros(n, dtype=bool)
    for attr, mask in drops:
        new = mask & ~dropped
        setattr(stats, attr, getattr(stats, attr) + int(np.count_nonzero(new)))
        dropped |= mask
    stats.note_bad_lines(table.name, table.line[bad_value])
    return _runs_to_segments(
        table.name,
        np.where(t_ok, t, 0.0),
        z,
        table.line,
        ~dropped,
        SPOTTER_DT_S,
        "",
        highpass_hz=highpass_hz,
        lowpass_hz=lowpass_hz,
        min_duration_s=min_duration_s,
        min_hm0_m=min_hm0_m,
        max_long_period_fraction=max_long_period_fraction,
        stats=stats,
    )


def spotter_loc_file(flt_path: str | os.PathLike) -> Path | None:
    """The ``*_LOC.csv`` beside a ``*_FLT.csv`` (same case), or None."""
    p = Path(flt_path)
    stem = p.name[: -len(SPOTTER_FILE_SUFFIX)]
    suffix = p.name[len(stem) :]
    loc_suffix = "".join(a.upper() if b.isupper() else a for a, b in zip("_loc.csv", suffix, strict=True))
    cand = p.with_name(stem + loc_suffix)
    return cand if cand.is_file() else None


def spotter_files(src_dir: str | os.PathLike) -> list[Path]:
    """The ``*_FLT.csv`` files under ``src_dir`` or ``src_dir/spotter_pnnl``."""
    src = Path(src_dir)
    if (src / SPOTTER_SUBDIR).is_dir():
        src = src / SPOTTER_SUBDIR
    files = sorted(p for p in src.iterdir() if p.name.lower().endswith(SPOTTER_FILE_SUFFIX))
    if not files:
        raise DataImportError(f"{src}: no *{SPOTTER_FILE_SUFFIX} files found")
    return files


def import_spotter(
    src_dir: str | os.PathLike = DEFAULT_SRC_DIR,
    *,
    highpass_hz: float = DEFAULT_HIGHPASS_HZ,
    lowpass_hz: float | None = DEFAULT_LOWPASS_HZ,
    min_duration_s: float = DEFAULT_MIN_DURATION_S,
    min_hm0_m: float = DEFAULT_MIN_HM0_SPOTTER_M,
    max_long_period_fraction: float | None = DEFAULT_MAX_LONG_PERIOD_FRACTION_SPOTTER,
    max_speed_m_s: float | None = SPOTTER_MAX_SPEED_M_S,
    stats: ImportStats | None = None,
    files: Sequence[str | os.PathLike] | None = None,
) -> list[Segment]:
    """Import all Spotter ``*_FLT.csv`` files into one time-ordered segment list.

    ``src_dir`` is the ``ship_motion`` folder (or the ``spotter_pnnl`` folder
    itself); ``files`` overrides the file search.
    """
    stats = stats if stats is not None else ImportStats()
    paths = [Path(p) for p in files] if files is not None else spotter_files(src_dir)
    segs: list[Segment] = []
    for path in paths:
        table = read_table(path, parse_spotter)
        stats.files += 1
        loc = None
        if max_speed_m_s is not None:
            loc_path = spotter_loc_file(path)
            if loc_path is None:
                stats.files_without_loc.append(path.name)
            else:
                loc = read_table(loc_path, parse_spotter_loc)
        segs += spotter_segments(
            table,
            highpass_hz=highpass_hz,
            lowpass_hz=lowpass_hz,
            min_duration_s=min_duration_s,
            min_hm0_m=min_hm0_m,
            max_long_period_fraction=max_long_period_fraction,
            loc=loc,
            max_speed_m_s=max_speed_m_s,
            stats=stats,
        )
    return enforce_segment_gaps(segs, min_duration_s=min_duration_s, stats=stats)


# ---------------------------------------------------------------------------
# USV
# ---------------------------------------------------------------------------

USV_COLUMNS = (USV_SESSION_COL, USV_TIME_COL, USV_FIX_COL, USV_ALT_COL)


def parse_usv(lines: Iterable[str], name: str) -> Table:
    """Parse ``usv_rtk_5hz_parsed.csv`` (only the used columns)."""
    return parse_csv_table(lines, name, USV_COLUMNS)


def usv_segments(
    table: Table,
    *,
    highpass_hz: float = DEFAULT_HIGHPASS_HZ,
    lowpass_hz: float | None = DEFAULT_LOWPASS_HZ,
    min_duration_s: float = DEFAULT_MIN_DURATION_S,
    min_hm0_m: float = DEFAULT_MIN_HM0_USV_M,
    max_long_period_fraction: float | None = DEFAULT_MAX_LONG_PERIOD_FRACTION_USV,
    stats: ImportStats | None = None,
) -> list[Segment]:
    """Conditioned segments of the parsed USV table, one or more per session (pure)."""
    stats = stats if stats is not None else ImportStats()
    session = table.columns[USV_SESSION_COL]
    t = table.columns[USV_TIME_COL]
    fix = table.columns[USV_FIX_COL]
    alt = table.columns[USV_ALT_COL]
    stats.rows_read += t.size
    bad_value = ~(np.isfinite(session) & np.isfinite(t) & np.isfinite(alt))
    stats.rows_bad_value += int(np.count_nonzero(bad_value))
    stats.note_bad_lines(table.name, table.line[bad_value])
    not_rtk = ~bad_value & (fix != USV_RTK_FIXED)
    stats.rows_not_rtk += int(np.count_nonzero(not_rtk))
    usable = ~bad_value & ~not_rtk

    ids = list(dict.fromkeys(session[np.isfinite(session)].tolist()))  # file order
    rows = {s: np.flatnonzero((session == s) & usable) for s in ids}
    ids = [s for s in ids if rows[s].size > 0]
    spans = [(float(t[rows[s]].min()), float(t[rows[s]].max())) for s in ids]
    kept_ids = [ids[i] for i in drop_overlapping(spans)]
    stats.sessions_dropped_overlap += [f"{s:g}" for s in ids if s not in kept_ids]

    segs: list[Segment] = []
    for s in kept_ids:
        r = np.flatnonzero(session == s)  # all rows, so dropped ones still split
        ts, keep = t[r], usable[r]
        nonincr = np.zeros(r.size, dtype=bool)
        k = np.flatnonzero(keep)
        nonincr[k] = non_increasing_mask(ts[k])
        stats.rows_non_increasing += int(np.count_nonzero(nonincr))
        segs += _runs_to_segments(
            table.name,
            np.where(np.isfinite(ts), ts, 0.0),
            alt[r],
            table.line[r],
            keep & ~nonincr,
            USV_DT_S,
            f" session {s:g}",
            highpass_hz=highpass_hz,
            lowpass_hz=lowpass_hz,
            min_duration_s=min_duration_s,
            min_hm0_m=min_hm0_m,
            max_long_period_fraction=max_long_period_fraction,
            stats=stats,
        )
    return enforce_segment_gaps(segs, min_duration_s=min_duration_s, stats=stats)


def usv_file(src: str | os.PathLike) -> Path:
    """The USV table: ``src`` itself if a file, else found under ``src``."""
    p = Path(src)
    for cand in (p, p / USV_FILE, p / USV_SUBDIR / USV_FILE):
        if cand.is_file():
            return cand
    raise DataImportError(f"{p}: {USV_FILE} not found")


def import_usv(
    src_dir: str | os.PathLike = DEFAULT_SRC_DIR,
    *,
    highpass_hz: float = DEFAULT_HIGHPASS_HZ,
    lowpass_hz: float | None = DEFAULT_LOWPASS_HZ,
    min_duration_s: float = DEFAULT_MIN_DURATION_S,
    min_hm0_m: float = DEFAULT_MIN_HM0_USV_M,
    max_long_period_fraction: float | None = DEFAULT_MAX_LONG_PERIOD_FRACTION_USV,
    stats: ImportStats | None = None,
) -> list[Segment]:
    """Import the USV RTK table (``src_dir``: ``ship_motion``, its USV folder, or the file)."""
    stats = stats if stats is not None else ImportStats()
    path = usv_file(src_dir)
    table = read_table(path, parse_usv)
    stats.files += 1
    return usv_segments(
        table,
        highpass_hz=highpass_hz,
        lowpass_hz=lowpass_hz,
        min_duration_s=min_duration_s,
        min_hm0_m=min_hm0_m,
        max_long_period_fraction=max_long_period_fraction,
        stats=stats,
    )


# ---------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------


def record_arrays(segments: Sequence[Segment]) -> tuple[np.ndarray, np.ndarray]:
    """``(time_s, heave_m)`` of the record as written: time from the first sample,
    rounded to the written precision. Raises ValueError if the record would not
    load as the given segments (non-finite, overlapping, non-increasing, or a
    segment boundary not wider than ``LOADER_GAP_FACTOR`` median intervals)."""
    if not segments:
        raise ValueError("no segments to write")
    segs = sorted(segments, key=lambda s: s.start_s)
    t_unix = np.concatenate([s.time_s for s in segs])
    z = np.concatenate([s.heave_up_m for s in segs])
    if not (np.all(np.isfinite(t_unix)) and np.all(np.isfinite(z))):
        raise ValueError("non-finite time or heave")
    t_rel = np.round(t_unix - t_unix[0], TIME_DECIMALS)
    dt = np.diff(t_rel)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        raise ValueError(
            f"time not strictly increasing at sample {i + 1} (t={t_rel[i + 1]} s)"
            " (overlapping segments or sub-millisecond spacing)"
        )
    if len(segs) > 1:
        limit_s = LOADER_GAP_FACTOR * float(np.median(dt))
        ends = np.cumsum([s.time_s.size for s in segs])[:-1]
        for k, e in enumerate(ends):
            if not t_rel[e] - t_rel[e - 1] > limit_s:
                raise ValueError(
                    f"gap between segments {k} and {k + 1} is {t_rel[e] - t_rel[e - 1]:.3f} s, "
                    f"not > {limit_s:.3f} s: the loader would merge them"
                )
    return t_rel, np.round(z, HEAVE_DECIMALS)


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_record_csv(path: str | os.PathLike, segments: Sequence[Segment]) -> Path:
    """Write segments as a ``time_s,heave_m`` record CSV, atomically."""
    t_rel, z = record_arrays(segments)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        os.chmod(tmp, 0o666 & ~_current_umask())  # mkstemp makes it 0600
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(",".join(RECORD_HEADER) + "\n")
            np.savetxt(fh, np.column_stack((t_rel, z)), fmt=(TIME_FORMAT, HEAVE_FORMAT), delimiter=",")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


# ---------------------------------------------------------------------------
# Summaries and CLI
# ---------------------------------------------------------------------------


def peak_period_s(heave_m: np.ndarray, dt_s: float, f_lo_hz: float, f_hi_hz: float) -> float:
    """Tp = 1 / frequency of the Welch-spectrum peak within [f_lo_hz, f_hi_hz]."""
    fs_hz = 1.0 / dt_s
    nperseg = min(heave_m.size, int(round(WELCH_WINDOW_S * fs_hz)))
    if nperseg < 8:
        return math.nan
    f, pxx = signal.welch(heave_m, fs=fs_hz, nperseg=nperseg)
    band = (f >= f_lo_hz) & (f <= f_hi_hz)
    if not np.any(band) or not np.any(pxx[band] > 0):
        return math.nan
    return 1.0 / float(f[band][np.argmax(pxx[band])])


def summarize(
    segments: Sequence[Segment],
    highpass_hz: float = DEFAULT_HIGHPASS_HZ,
    lowpass_hz: float | None = DEFAULT_LOWPASS_HZ,
) -> list[SegmentSummary]:
    f_hi = lowpass_hz if lowpass_hz else math.inf
    return [
        SegmentSummary(
            s.start_s,
            s.duration_s,
            s.time_s.size,
            s.hm0_m,
            peak_period_s(s.heave_up_m, s.dt_s, highpass_hz, f_hi),
            s.source,
        )
        for s in segments
    ]


def _add_filter_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--src", type=Path, default=DEFAULT_SRC_DIR, help=f"ship_motion data folder (default {DEFAULT_SRC_DIR})"
    )
    p.add_argument("--highpass-hz", type=float, default=DEFAULT_HIGHPASS_HZ)
    p.add_argument("--lowpass-hz", type=float, default=DEFAULT_LOWPASS_HZ, help="0 disables the low-pass")
    p.add_argument("--min-duration-s", type=float, default=DEFAULT_MIN_DURATION_S)
    p.add_argument(
        "--min-hm0",
        type=float,
        default=None,
        metavar="M",
        help=f"drop segments with Hm0 below M metres (default {DEFAULT_MIN_HM0_USV_M} "
        f"for usv, {DEFAULT_MIN_HM0_SPOTTER_M} for spotter)",
    )
    p.add_argument(
        "--max-long-period-fraction",
        type=float,
        default=None,
        metavar="F",
        help=f"drop {QUALITY_WINDOW_S:g} s windows where more than F of the variance "
        f"is at periods > {LONG_PERIOD_S:g} s (default "
        f"{DEFAULT_MAX_LONG_PERIOD_FRACTION_SPOTTER} for spotter, off for usv; "
        "1 disables)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m tools.import_ship_data",
        description="Convert measured heave datasets into recorded-motion CSV (time_s,heave_m).",
    )
    sub = parser.add_subparsers(dest="dataset", required=True)
    for name in ("spotter", "usv", "all"):
        if name == "all":
            p = sub.add_parser(name, help="import both, writing DIR/spotter.csv and DIR/usv.csv")
            p.add_argument("--out-dir", type=Path, required=True)
        else:
            p = sub.add_parser(name, help=f"import the {name} dataset")
            p.add_argument("--out", type=Path, required=True, help="output CSV file")
        _add_filter_args(p)
        if name != "usv":
            p.add_argument(
                "--max-buoy-speed-m-s",
                type=float,
                default=SPOTTER_MAX_SPEED_M_S,
                metavar="V",
                help="spotter: drop data around GPS fixes between "
                "which the buoy moved faster than V (carried or towed); 0 disables",
            )
    return parser


IMPORTERS = {
    "spotter": (import_spotter, DEFAULT_MIN_HM0_SPOTTER_M, DEFAULT_MAX_LONG_PERIOD_FRACTION_SPOTTER),
    "usv": (import_usv, DEFAULT_MIN_HM0_USV_M, DEFAULT_MAX_LONG_PERIOD_FRACTION_USV),
}


def _run_one(dataset: str, args: argparse.Namespace, out: Path) -> int:
    importer, default_min_hm0, default_max_lpf = IMPORTERS[dataset]
    lowpass_hz = args.lowpass_hz if args.lowpass_hz and args.lowpass_hz > 0 else None
    kwargs = {}
    if dataset == "spotter":
        v = args.max_buoy_speed_m_s
        kwargs["max_speed_m_s"] = v if v and v > 0 else None
    stats = ImportStats()
    t0 = time.perf_counter()
    segments = importer(
        args.src,
        highpass_hz=args.highpass_hz,
        lowpass_hz=lowpass_hz,
        min_duration_s=args.min_duration_s,
        min_hm0_m=default_min_hm0 if args.min_hm0 is None else args.min_hm0,
        max_long_period_fraction=(
            default_max_lpf if args.max_long_period_fraction is None else args.max_long_period_fraction
        ),
        stats=stats,
        **kwargs,
    )
    t_import = time.perf_counter() - t0
    print(f"{dataset}: {len(segments)} segment(s)")
    for i, s in enumerate(summarize(segments, args.highpass_hz, lowpass_hz), start=1):
        print(s.line(i))
    for line in stats.summary_lines():
        print(f"  {line}")
    if not segments:
        print(f"{dataset}: no segment kept, nothing written", file=sys.stderr)
        return 1
    write_record_csv(out, segments)
    total_s = sum(s.duration_s for s in segments)
    n = sum(s.time_s.size for s in segments)
    hm0_all = hm0_m(np.concatenate([s.heave_up_m for s in segments]))
    print(
        f"{dataset}: total {len(segments)} segments, {total_s:.0f} s ({total_s / 3600:.2f} h), "
        f"{n} samples, Hm0 {hm0_all:.3f} m; imported in {t_import:.2f} s; wrote {out}"
    )
    return 0


def _check_args(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if not args.highpass_hz > 0:
        parser.error("--highpass-hz must be > 0")
    if args.lowpass_hz and 0 < args.lowpass_hz <= args.highpass_hz:
        parser.error("--lowpass-hz must exceed --highpass-hz (or be 0 to disable it)")
    if args.min_duration_s < 0:
        parser.error("--min-duration-s must be >= 0")
    lpf = args.max_long_period_fraction
    if lpf is not None and not lpf > 0:
        parser.error("--max-long-period-fraction must be > 0 (1 disables the screen)")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _check_args(parser, args)
    try:
        if args.dataset == "all":
            rc = 0
            for dataset in IMPORTERS:
                rc = max(rc, _run_one(dataset, args, args.out_dir / f"{dataset}.csv"))
            return rc
        return _run_one(args.dataset, args, args.out)
    except (DataImportError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
