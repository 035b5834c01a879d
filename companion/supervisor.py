"""Safety supervisor and landing phases: pure decisions on estimates and ages.

========== ==================================================================================
phase      meaning
========== ==================================================================================
gates      waiting for the start-up gates (vehicle, beacon, streams, origin)
takeoff    (``--takeoff``) GUIDED, arm, climb to the approach height above the pad
approach   holding over the pad at the approach height until settled
landing    the guidance law flies the descent
touchdown  contact detected; pressed onto the deck, the disarm asked for until confirmed
climb-out  an abort near the deck: climbing clear of it before the hand-back
done       summary written
aborted    the supervisor gave up: climb away and hand back to the autopilot
========== ==================================================================================

Watchdogs, checked every guidance tick (vehicle time):

- vehicle state older than ``vehicle_stale_s`` (0.5 s) or beacon older than
  ``ship_stale_s`` (0.6 s; 1.5 s let a descent at 1 m/s go on blind into the deck in the
  fault matrix), and within ``near_deck_m`` (2 m) of the pad older than 0.3 s and 0.45 s:
  **hold**. The hold is a *velocity* target (the autopilot's own loop flies it on its own
  fresh state, so it works with the companion's view of the vehicle stale too): move
  with the pad's last known horizontal velocity, and within 2 m of the highest the deck
  has been in the beacon's last 30 s climb away (the issue's "zero relative acceleration" would keep a descent going
  towards a deck no longer seen). The vehicle's state still stale ``abort_after_s`` (2 s)
  later, or the beacon ``ship_abort_after_s`` (15 s) later: **abort** (climb, hand back).
  The hold keeps the vehicle clear of the deck on the autopilot's own loop, so a beacon
  outage can be waited out; the companion blind to its own vehicle cannot wait long.
- a beacon outage in the landing phase that stayed stale ``resume_wait_outage_s`` (2 s)
  or more ends in a **hold** until the beacon has been fresh again for ``resume_after_s``
  (4.5 s), then the landing resumes from where the hold left the vehicle (a shorter
  spell, the few lost fixes of a lossy link, resumes at once, as before). The wait
  refills the deck's 4 s heave history (``companion.observation.HEAVE_LAGS_S``) and the
  pad-acceleration filter from real fixes: straight after the outage they hold a line
  drawn across the gap. Before 2026-12-17 the abort came 2 s into any outage, and every
  3 s and 10 s beacon dropout of the fault matrix ended in one.
- non-finite observation or action: **abort** at once.
- outside the geofence (``fence_radius_m`` from the pad, ``fence_height_m`` above it) or
  longer than ``time_limit_s`` in the landing phase: **abort**.
- in the approach, more than ``approach_max_drop_m`` (6 m) below its height, or not settled
  within ``approach_time_limit_s``: **abort** (it drifted; the landing never began).
- the pilot or the autopilot leaves GUIDED or OFFBOARD (or disarms) while we command: **stop
  commanding at once** and report (``mode_lost``), never fight the pilot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum


class Phase(StrEnum):
    GATES = "gates"
    TAKEOFF = "takeoff"
    APPROACH = "approach"
    LANDING = "landing"
    TOUCHDOWN = "touchdown"
    CLIMB_OUT = "climb-out"
    DONE = "done"
    ABORTED = "aborted"


class Verdict(StrEnum):
    OK = "ok"
    HOLD = "hold"
    ABORT = "abort"
    MODE_LOST = "mode_lost"


@dataclass(frozen=True)
class Limits:
    vehicle_stale_s: float = 0.5
    ship_stale_s: float = 0.6  # six beacon fixes at 10 Hz: blind descent ends within 0.6 s
    # Nearer the deck than near_deck_m (height over the pad), tighter limits: a descent
    # there has no time to spare (0.5 s loss bursts hit the deck at up to 0.8 m/s).
    near_deck_m: float = 2.0
    vehicle_stale_near_deck_s: float = 0.3  # six LOCAL_POSITION_NED at 20 Hz
    ship_stale_near_deck_s: float = 0.45
    abort_after_s: float = 2.0  # the vehicle's own state lost this long: abort
    ship_abort_after_s: float = 15.0  # the beacon lost this long: abort (the hold waits it out until then)
    resume_after_s: float = 4.5  # after a beacon outage in the landing: fresh this long before the law flies again
    resume_wait_outage_s: float = 2.0  # ...an outage stale this long or more (a lossy link's bursts: none)
    fence_radius_m: float = 8.0
    fence_height_m: float = 30.0
    time_limit_s: float = 60.0
    # The approach holds approach_height_m over the pad; more than this below it, or
    # unsettled this long, it has failed (a drift must not reach the deck before the landing starts).
    approach_max_drop_m: float = 6.0
    approach_time_limit_s: float = 60.0


@dataclass
class Check:
    verdict: Verdict
    reason: str = ""


class Supervisor:
    """Holds the phase and the stale timers; ``check`` returns the verdict of one tick."""

    def __init__(self, limits: Limits | None = None, approach_height_m: float = 10.0):
        self.limits = limits or Limits()
        self.approach_floor_m = approach_height_m - self.limits.approach_max_drop_m
        self.phase = Phase.GATES
        self.ours = "GUIDED"  # the autopilot's mode the companion flies in (PX4: OFFBOARD)
        self.vehicle_stale_since_s: float | None = None
        self.ship_stale_since_s: float | None = None
        # when a beacon outage in the landing ended (inf: not yet); None: none to recover from
        self.ship_back_since_s: float | None = None
        self.phase_since_s: float | None = None  # vehicle time the phase began
        self.events: dict[str, int] = {
            "hold": 0,
            "abort": 0,
            "mode_lost": 0,
            "stale_vehicle": 0,
            "stale_ship": 0,
            "non_finite": 0,
            "geofence": 0,
            "time_limit": 0,
            "approach": 0,
            "false_contact": 0,  # a touchdown read from the estimates that the vehicle then flew clear of
        }

    def enter(self, phase: Phase, now_s: float) -> None:
        self.phase = phase
        self.phase_since_s = now_s

    def _since(self, since_s: float | None, stale: bool, now_s: float, event: str) -> float | None:
        """A stale timer: when this spell of staleness began (counted once), None when fresh."""
        if not stale:
            return None
        if since_s is None:
            self.events[event] += 1
            return now_s
        return since_s

    def stale_limits(self, rel_pos_ned_m=None) -> tuple[float, float]:
        """The vehicle's and the beacon's stale limits at this height over the pad
        (``rel_pos_ned_m``: vehicle minus pad, NED; None: unknown, the far limits)."""
        lim = self.limits
        if rel_pos_ned_m is not None and -rel_pos_ned_m[2] < lim.near_deck_m:
            return lim.vehicle_stale_near_deck_s, lim.ship_stale_near_deck_s
        return lim.vehicle_stale_s, lim.ship_stale_s

    def check(
        self,
        now_s: float,
        vehicle_age_s: float,
        ship_age_s: float,
        guided_armed: bool,
        rel_pos_ned_m=None,
        values_finite: bool = True,
    ) -> Check:
        lim = self.limits
        if not guided_armed:
            self.events["mode_lost"] += 1
            return Check(Verdict.MODE_LOST, f"vehicle left {self.ours} or disarmed")
        if not values_finite:
            self.events["non_finite"] += 1
            self.events["abort"] += 1
            return Check(Verdict.ABORT, "non-finite observation or action")
        vehicle_limit, ship_limit = self.stale_limits(rel_pos_ned_m)
        vehicle_stale = not vehicle_age_s <= vehicle_limit  # NaN ages are stale
        ship_stale = not ship_age_s <= ship_limit
        stale = [f"vehicle state {vehicle_age_s:.2f} s old"] * vehicle_stale
        stale += [f"ship beacon {ship_age_s:.2f} s old"] * ship_stale
        self.vehicle_stale_since_s = self._since(self.vehicle_stale_since_s, vehicle_stale, now_s, "stale_vehicle")
        self.ship_stale_since_s = self._since(self.ship_stale_since_s, ship_stale, now_s, "stale_ship")
        if stale:
            long_outage = ship_stale and now_s - self.ship_stale_since_s >= lim.resume_wait_outage_s
            if long_outage and self.phase == Phase.LANDING:
                self.ship_back_since_s = math.inf  # an outage to recover from, not over yet
            lost_too_long = (vehicle_stale and now_s - self.vehicle_stale_since_s >= lim.abort_after_s) or (
                ship_stale and now_s - self.ship_stale_since_s >= lim.ship_abort_after_s
            )
            if lost_too_long:
                self.events["abort"] += 1
                return Check(Verdict.ABORT, "; ".join(stale))
            self.events["hold"] += 1
            return Check(Verdict.HOLD, "; ".join(stale))
        if rel_pos_ned_m is not None:
            horizontal = math.hypot(rel_pos_ned_m[0], rel_pos_ned_m[1])
            height = -rel_pos_ned_m[2]
            if horizontal > lim.fence_radius_m or height > lim.fence_height_m:
                self.events["geofence"] += 1
                self.events["abort"] += 1
                return Check(Verdict.ABORT, f"geofence: {horizontal:.1f} m off, {height:.1f} m up")
        if self.ship_back_since_s is not None:
            self.ship_back_since_s = min(self.ship_back_since_s, now_s)
            back_s = now_s - self.ship_back_since_s
            if back_s < lim.resume_after_s and self.phase == Phase.LANDING:
                self.events["hold"] += 1
                return Check(Verdict.HOLD, f"ship beacon back: resuming in {lim.resume_after_s - back_s:.1f} s")
            self.ship_back_since_s = None
        if self.phase == Phase.APPROACH:
            if rel_pos_ned_m is not None and -rel_pos_ned_m[2] < self.approach_floor_m:
                self.events["approach"] += 1
                self.events["abort"] += 1
                return Check(
                    Verdict.ABORT,
                    f"approach {-rel_pos_ned_m[2]:.1f} m over the pad, below its {self.approach_floor_m:g} m floor",
                )
            if self.phase_since_s is not None and now_s - self.phase_since_s > lim.approach_time_limit_s:
                self.events["approach"] += 1
                self.events["abort"] += 1
                return Check(Verdict.ABORT, f"approach not settled in {lim.approach_time_limit_s:.0f} s")
        if self.phase == Phase.LANDING and self.phase_since_s is not None:
            if now_s - self.phase_since_s > lim.time_limit_s:
                self.events["time_limit"] += 1
                self.events["abort"] += 1
                return Check(Verdict.ABORT, f"landing took longer than {lim.time_limit_s:.0f} s")
        return Check(Verdict.OK)
