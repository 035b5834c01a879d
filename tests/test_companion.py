"""The companion fed synthetic MAVLink messages and a fake clock: no sockets."""

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pymap3d
import pytest
from pymavlink import mavutil

from companion.app import GUIDED, IMU_FALLBACK_AFTER_S, Companion, CompanionConfig
from companion.estimator import GRAVITY_M_S2
from companion.flavour import COPTER_MODES
from companion.guidance import CalmDescent, PidRel, PpoGuidance, make_descent
from companion.policy import Policy
from companion.supervisor import Limits, Phase, Verdict
from sitl.autopilot import body_from_ned
from training.env import EnvConfig, LandingCore
from vsqp_common.px4_modes import px4_custom_mode

mavlink = mavutil.mavlink
ORIGIN = (51.9, 3.5, 5.0)


class Msg:
    def __init__(self, mtype, sysid=1, compid=1, **fields):
        self._type, self._sys, self._comp = mtype, sysid, compid
        self.__dict__.update(fields)

    def get_type(self):
        return self._type

    def get_srcSystem(self):
        return self._sys

    def get_srcComponent(self):
        return self._comp


@dataclass
class Outbox:
    setpoints: list = field(default_factory=list)
    commands: list = field(default_factory=list)
    modes: list = field(default_factory=list)
    sub_modes: list = field(default_factory=list)
    texts: list = field(default_factory=list)
    velocities: list = field(default_factory=list)
    params: list = field(default_factory=list)
    reads: list = field(default_factory=list)
    timesyncs: list = field(default_factory=list)

    def setpoint(self, accel, time_boot_ms):
        self.setpoints.append((time_boot_ms, np.array(accel)))

    def velocity(self, vel, time_boot_ms):
        self.velocities.append((time_boot_ms, np.array(vel)))

    def param_set(self, name, value):
        self.params.append((name, value))

    def param_read(self, name):
        self.reads.append(name)

    def timesync(self, ts1):
        self.timesyncs.append(ts1)

    def command(self, command, *params):
        self.commands.append((command, params))

    def set_mode(self, base_mode, custom_mode, custom_sub_mode=0.0):
        self.modes.append(custom_mode)
        self.sub_modes.append(custom_sub_mode)

    def status(self, severity, text):
        self.texts.append(text)


def heartbeat(mode=GUIDED, armed=True, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return Msg("HEARTBEAT", type=mavlink.MAV_TYPE_QUADROTOR, autopilot=autopilot, base_mode=base, custom_mode=mode)


def origin_msg(mtype, north_deg=0.0):
    """A GPS_GLOBAL_ORIGIN (or HOME_POSITION) at ORIGIN, ``north_deg`` of latitude north."""
    return Msg(
        mtype,
        latitude=int((ORIGIN[0] + north_deg) * 1e7),
        longitude=int(ORIGIN[1] * 1e7),
        altitude=int(ORIGIN[2] * 1000),
    )


def other_heartbeat(mav_type, autopilot, sysid=1, compid=1):
    """A HEARTBEAT of something that is not the vehicle's autopilot (no mode, not armed)."""
    return Msg("HEARTBEAT", sysid=sysid, compid=compid, type=mav_type, autopilot=autopilot, base_mode=0, custom_mode=0)


def ship_heartbeat():
    return other_heartbeat(mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_GENERIC, sysid=17)


def vehicle_msgs(t_s, pos, vel, acc, imu="HIGHRES_IMU"):
    tb = int(round(t_s * 1000))
    f_ned = np.asarray(acc) - [0, 0, GRAVITY_M_S2]
    roll, pitch = 0.1, -0.05
    f_body = body_from_ned(roll, pitch, 0.0) @ f_ned
    if imu == "HIGHRES_IMU":
        imu_msg = Msg("HIGHRES_IMU", time_usec=tb * 1000, xacc=f_body[0], yacc=f_body[1], zacc=f_body[2])
    else:  # SCALED_IMU: milli-g
        mg = [int(round(x * 1000 / GRAVITY_M_S2)) for x in f_body]
        imu_msg = Msg("SCALED_IMU", time_boot_ms=tb, xacc=mg[0], yacc=mg[1], zacc=mg[2])
    return [
        Msg("LOCAL_POSITION_NED", time_boot_ms=tb, x=pos[0], y=pos[1], z=pos[2], vx=vel[0], vy=vel[1], vz=vel[2]),
        Msg("ATTITUDE", time_boot_ms=tb, roll=roll, pitch=pitch, yaw=0.0),
        imu_msg,
    ]


def ship_msg(t_s, pos, vel):
    lat, lon, alt = pymap3d.ned2geodetic(*pos, *ORIGIN)
    return Msg(
        "GLOBAL_POSITION_INT",
        sysid=17,
        time_boot_ms=int(t_s * 1000),
        lat=int(round(lat * 1e7)),
        lon=int(round(lon * 1e7)),
        alt=int(round(alt * 1000)),
        relative_alt=0,
        vx=int(round(vel[0] * 100)),
        vy=int(round(vel[1] * 100)),
        vz=int(round(vel[2] * 100)),
        hdg=0,
    )


class World:
    """Feeds a companion consistent messages of a vehicle and a pad (its own simple motion)."""

    def __init__(self, comp, pad_pos=(0.0, 0.0, 0.0), veh_pos=(0.0, 0.0, -10.0)):
        self.comp, self.t = comp, 0.0
        self.veh = [np.array(veh_pos, float), np.zeros(3), np.zeros(3)]
        self.pad = [np.array(pad_pos, float), np.zeros(3)]
        self.mode, self.armed = GUIDED, True
        self.autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        self.landed_state = mavlink.MAV_LANDED_STATE_IN_AIR
        self.vehicle_alive = self.ship_alive = True
        self.imu = "HIGHRES_IMU"  # or SCALED_IMU: an ArduPilot build without HIGHRES_IMU
        self.params = {"GUID_TIMEOUT": 3.0, "COM_OF_LOSS_T": 1.0}  # what the autopilot answers a read with
        self._reads_answered = 0

    def feed(self, m):
        self.comp.on_message(m, self.t)  # mono clock == vehicle clock (speed-up 1)

    def start(self):
        self.feed(heartbeat(self.mode, self.armed, self.autopilot))
        self.feed(origin_msg("GPS_GLOBAL_ORIGIN"))
        self.feed(ship_heartbeat())

    def step(self, dt=0.05):
        self.t += dt
        out = self.comp.out
        if self.vehicle_alive and len(getattr(out, "reads", ())) > self._reads_answered:
            for name in out.reads[self._reads_answered :]:
                if name in self.params:
                    self.feed(Msg("PARAM_VALUE", param_id=name, param_value=self.params[name]))
            self._reads_answered = len(out.reads)
        if self.vehicle_alive:
            if round(self.t * 20) % 20 == 0:
                self.feed(heartbeat(self.mode, self.armed, self.autopilot))
            if round(self.t * 20) % 4 == 0:
                self.feed(Msg("EXTENDED_SYS_STATE", vtol_state=3, landed_state=self.landed_state))
            for m in vehicle_msgs(self.t, *self.veh, imu=self.imu):
                self.feed(m)
        if self.ship_alive and round(self.t * 20) % 2 == 0:
            self.feed(ship_msg(self.t, *self.pad))
            if round(self.t * 20) % 20 == 0:
                self.feed(ship_heartbeat())
        if round(self.t * 20) % 2 == 0:
            self.comp.tick(self.t)

    def run(self, seconds, dt=0.05):
        for _ in range(int(round(seconds / dt))):
            self.step(dt)


def make(law=None, **cfg):
    out = Outbox()
    comp = Companion(CompanionConfig(guidance="pid-rel", approach_settle_s=0.5, **cfg), law or PidRel(1), out)
    return comp, out


def random_policy(layout="deck12-v1", seed=0):
    rng = np.random.default_rng(seed)
    size = 12 if layout == "deck12-v1" else 9
    w = (rng.normal(size=(16, size)), rng.normal(size=(3, 16)) * 0.3)
    b = (rng.normal(size=16) * 0.1, rng.normal(size=3) * 0.1)
    return Policy(layout, "tanh", w, b, rng.normal(size=size), rng.uniform(0.5, 2, size), 10.0, 1e-8)


@pytest.mark.parametrize("layout", ["paper9-v1", "deck12-v1"])
def test_observation_equals_the_env_for_the_same_state(layout):
    """Fed the env's vehicle state and beacon fixes step by step, the companion observes
    what the env gives the policy (pad acceleration included: the same filter)."""
    core = LandingCore(1, EnvConfig(ship="paper-train", observation=layout), seeds=[4])
    core.reset_envs(np.array([0]))
    law = PpoGuidance(random_policy(layout))
    comp, _ = make(law)
    world = World(comp)
    world.start()
    t0 = 12.0
    for k in range(38):
        if k:
            core.step(np.array([[0.1, -0.2, 0.3]]))
        t = world.t = t0 + 0.1 * k
        v, pad = core.vehicle, core.pad
        for m in vehicle_msgs(t, v.pos_ned_m[0], v.vel_ned_m_s[0], v.accel_ned_m_s2[0]):
            comp.on_message(m, t)
        comp.on_message(ship_msg(t, pad.pos_ned_m[0], pad.vel_ned_m_s[0]), t)
    obs_companion = law.observe(comp.kinematics(t))
    # MAVLink quantisation: 1e-7 deg (1 cm), 1 mm, 1 cm/s
    assert np.all(np.abs(obs_companion - core.obs) <= 0.03), (obs_companion, core.obs)


def test_gates_then_landing_with_setpoints():
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(3.0)
    assert comp.supervisor.phase == Phase.LANDING
    assert out.setpoints and all(np.all(np.isfinite(a)) for _, a in out.setpoints)
    assert "Companion: gates passed" in out.texts


@pytest.mark.parametrize("every", [4, 2])
def test_gates_verify_stream_rates(every):
    """Vehicle state at 5 Hz, or at the 10 Hz an autopilot streams before it takes the
    request: the 20 Hz streams are not honoured, the gates hold."""
    comp, out = make(gate_timeout_s=3.0)
    world = World(comp)
    world.start()
    for _ in range(80):
        world.step(0.05)
        if round(world.t * 20) % every:
            comp.arrivals["LOCAL_POSITION_NED"].pop()
    assert comp.outcome == "aborted" and "LOCAL_POSITION_NED at 20 Hz" in comp.reason


def px4_world(**cfg):
    """A PX4 vehicle (HEARTBEAT.autopilot PX4, modes in PX4's encoding), armed in POSCTL."""
    comp, out = make(**cfg)
    world = World(comp)
    world.autopilot, world.mode = mavlink.MAV_AUTOPILOT_PX4, px4_custom_mode("POSCTL")
    return comp, out, world


def test_on_px4_a_hold_is_streamed_until_the_pilot_engages_offboard():
    """PX4 engages OFFBOARD only on a live setpoint stream: once the gates pass, the
    companion streams a zero-velocity hold (no acceleration target: the vehicle is not
    ours yet) and sets COM_OF_LOSS_T, not GUID_TIMEOUT; in OFFBOARD it approaches and
    lands; a switch out of OFFBOARD stops it at once, naming OFFBOARD."""
    comp, out, world = px4_world()
    world.start()
    world.run(3.0)
    assert comp.flavour.name == "px4" and comp.supervisor.phase == Phase.GATES and comp.outcome is None
    assert any("switch to OFFBOARD" in t for t in out.texts)
    assert comp.counts["prime_setpoints"] >= 10 and not out.setpoints  # a stream, at the tick rate
    assert all(np.array_equal(v, np.zeros(3)) for _, v in out.velocities)
    assert out.params and all(p == ("COM_OF_LOSS_T", 0.5) for p in out.params)  # not 0.3: PX4 does not come back
    world.mode = px4_custom_mode("OFFBOARD")
    world.run(3.0)
    assert comp.supervisor.phase in (Phase.APPROACH, Phase.LANDING) and out.setpoints
    world.mode = px4_custom_mode("POSCTL")  # the pilot takes it back
    world.feed(heartbeat(world.mode, world.armed, world.autopilot))
    n = len(out.setpoints)
    world.run(1.0)
    assert len(out.setpoints) == n and comp.outcome == "aborted" and "OFFBOARD" in comp.reason
    assert comp.summary()["autopilot"] == "px4"


def test_the_autopilots_dialect_is_kept_from_its_first_heartbeat():
    """A HEARTBEAT from the vehicle's ids in the other dialect (a spoof, or a second
    autopilot) is rejected and counted: its mode would mean something else."""
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(3.0)
    assert comp.flavour.name == "ardupilot" and comp.guided_armed()
    comp.on_message(heartbeat(px4_custom_mode("POSCTL"), True, mavlink.MAV_AUTOPILOT_PX4), world.t)
    assert comp.flavour.name == "ardupilot" and comp.guided_armed() and comp.counts["rejected"] >= 1
    world.run(1.0)
    assert comp.outcome is None


def test_on_px4_the_pilot_must_switch_within_the_gate_timeout():
    comp, out, world = px4_world(gate_timeout_s=2.0)
    world.start()
    world.run(5.0)
    assert comp.outcome == "aborted" and "not switched to OFFBOARD" in comp.reason and not out.setpoints


def test_on_px4_takeoff_is_refused_and_an_abort_hands_back_in_px4s_hold():
    comp, out, world = px4_world(takeoff=True)
    world.start()
    world.run(2.0)
    assert comp.outcome == "aborted" and "--takeoff" in comp.reason and not out.setpoints and not out.modes
    comp, out, world = px4_world()
    world.mode = px4_custom_mode("OFFBOARD")
    world.start()
    world.run(3.0)
    world.ship_alive = False  # the beacon goes silent: hold, then abort and hand back
    world.run(Limits().ship_abort_after_s + 2.0)
    assert comp.outcome == "aborted"
    _, main, sub = mavutil.px4_map["LOITER"]  # AUTO.LOITER, PX4's hold
    assert (out.modes[-1], out.sub_modes[-1]) == (main, sub)


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_engage_asks_for_the_companions_mode(dialect):
    """``engage``: once the gates pass the companion asks for GUIDED (on PX4, OFFBOARD after
    a second of setpoint stream, which Copter does not need) and approaches once granted."""
    if dialect == "px4":
        comp, out, world = px4_world(engage=True)
        ours, main = px4_custom_mode("OFFBOARD"), mavutil.px4_map["OFFBOARD"][1]
    else:
        comp, out = make(engage=True)
        world = World(comp)
        world.mode, ours, main = COPTER_MODES["LOITER"], GUIDED, GUIDED  # armed in LOITER
    world.start()
    streamed_at_ask = None
    for _ in range(120):
        world.step()
        if out.modes and world.mode != ours:
            assert out.modes[-1] == main  # the mode asked for
            streamed_at_ask = comp.counts["prime_setpoints"] if streamed_at_ask is None else streamed_at_ask
            world.mode = ours  # granted
    # on PX4 only after a second of stream at the 10 Hz tick (PX4 engages OFFBOARD on no less)
    assert streamed_at_ask >= (Companion.PRIME_S * 10 if dialect == "px4" else 0)
    assert comp.supervisor.phase in (Phase.APPROACH, Phase.LANDING) and out.setpoints
    assert (comp.counts["prime_setpoints"] > 0) is (dialect == "px4")
    assert any("engaging" in t for t in out.texts)


def test_the_hand_back_mode_is_checked_when_configured():
    with pytest.raises(ValueError, match="handback_mode"):
        CompanionConfig(handback_mode="ACRO")


def test_gate_timeout_names_what_is_missing():
    comp, out = make(gate_timeout_s=2.0)
    world = World(comp)
    world.start()
    world.ship_alive = False
    world.run(3.0)
    assert comp.outcome == "aborted" and "ship_position" in comp.reason
    assert not out.setpoints


def descending():
    """A companion 3 s into its landing over the test's world, and its outputs."""
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(3.0)
    assert comp.supervisor.phase == Phase.LANDING
    return comp, out, world


def test_stale_beacon_holds_then_aborts_and_hands_back():
    comp, out, world = descending()
    world.ship_alive = False
    world.run(1.7)  # past the 0.6 s limit: hold
    assert any("Hold" in t for t in out.texts) and comp.outcome is None
    world.run(Limits().ship_abort_after_s - 2.5)  # the hold waits for the beacon
    assert comp.outcome is None and comp.supervisor.phase == Phase.LANDING
    world.run(2.5)  # still stale: abort
    assert comp.outcome == "aborted" and "ship beacon" in comp.reason
    assert out.modes[-1] == 5  # LOITER
    assert comp.summary()["safety_events"]["hold"] > 0


def test_a_beacon_outage_holds_then_resumes_the_landing_once_the_deck_is_seen_again():
    """A 3 s beacon outage mid-descent: a hold (a velocity target, never an acceleration
    from the law), the beacon back, still a hold for ``resume_after_s`` (the deck's heave
    history refilled from real fixes), then the law flies the landing again."""
    comp, out, world = descending()
    world.ship_alive = False
    world.run(3.0)
    n_setpoints, n_velocities = len(out.setpoints), len(out.velocities)
    assert any("Hold: ship beacon" in t for t in out.texts) and comp.outcome is None
    world.ship_alive = True
    back = world.t
    resume_after_s = Limits().resume_after_s
    while len(out.setpoints) == n_setpoints and world.t - back < resume_after_s + 2.0:
        world.step()
    assert comp.outcome is None and comp.supervisor.phase == Phase.LANDING
    assert world.t - back == pytest.approx(resume_after_s, abs=0.2)  # the law again once the wait is over
    assert len(out.velocities) > n_velocities + 10 * (resume_after_s - 1.0)  # holding meanwhile
    assert any("resuming in" in t for t in out.texts)
    assert comp.supervisor.events["abort"] == 0
    # told when the hold began, when its cause changed and once a second: not at 10 Hz
    holds_told = [t for t in out.texts if t.startswith("Hold")]
    assert comp.supervisor.events["hold"] > 60 and 8 <= len(holds_told) <= 12


def abort_near_the_deck(pilot_takes_over=False, vehicle_silent=False, struck_by_deck=False):
    """A landing that runs past the time limit 0.4 m over the pad: the abort must climb
    clear of the deck before it hands back (the autopilot's LOITER holds height over the
    sea, and a heaving deck rises into it). The test's vehicle flies the velocity targets."""

    comp, out = make(approach_height_m=0.4, limits=Limits(time_limit_s=2.0))
    world = World(comp, veh_pos=(0.0, 0.0, -0.4))
    world.start()
    world.run(3.0)
    assert comp.supervisor.phase == Phase.LANDING
    heights = []
    for _ in range(200):
        if struck_by_deck and comp.supervisor.phase == Phase.CLIMB_OUT:
            if world.veh[1][2] <= 0.0:  # the deck comes up at 0.8 m/s relative, just under the vehicle
                world.veh[0], world.veh[1] = np.array([0.0, 0.0, -0.04]), np.array([0.0, 0.0, 0.8])
            else:  # and strikes it: the autopilot's crash disarm
                world.veh[0], world.veh[1] = np.zeros(3), np.zeros(3)
                world.armed = False
                world.feed(heartbeat(world.mode, world.armed))
        elif out.velocities and comp.supervisor.phase == Phase.CLIMB_OUT:
            world.veh[1] = out.velocities[-1][1]
            world.veh[0] = world.veh[0] + world.veh[1] * 0.05
            heights.append(-world.veh[0][2])
            if pilot_takes_over and heights[-1] > 1.0:
                world.mode = 5
                world.feed(heartbeat(world.mode, world.armed))
            world.vehicle_alive = not vehicle_silent
        world.step()
        if comp.outcome:
            break
    return comp, out, heights


def test_an_abort_near_the_deck_climbs_clear_before_handing_back():
    comp, out, heights = abort_near_the_deck()
    assert comp.outcome == "aborted" and "landing took longer" in comp.reason and "climbed out" in comp.reason
    assert heights and heights[-1] >= Companion.CLIMB_OUT_HEIGHT_M and out.modes[-1] == 5  # then LOITER
    assert all(v[1][2] <= -Companion.HOLD_CLIMB_M_S for v in out.velocities[-len(heights) :])  # up at 1 m/s or more


def test_a_climb_out_on_a_silent_vehicle_link_hands_back_after_its_time_limit():
    """No vehicle state after the abort: the companion cannot see the height, so it climbs
    (the autopilot flies the velocity target on its own state) for CLIMB_OUT_MAX_S, then
    hands back."""
    comp, out, heights = abort_near_the_deck(vehicle_silent=True)
    assert comp.outcome == "aborted" and "climbed out" in comp.reason and out.modes[-1] == 5
    assert len(heights) * 0.05 == pytest.approx(Companion.CLIMB_OUT_MAX_S, abs=0.15)


def test_a_deck_strike_during_the_climb_out_is_reported_as_one():
    """The deck rises into a vehicle that climbs away after an abort and the autopilot
    disarms it (a crash): the summary says so, with the impact and the verdict "abort"
    (the companion was aborting on fresh data), not a vehicle that left GUIDED."""
    comp, out, _ = abort_near_the_deck(struck_by_deck=True)
    s = comp.summary()
    assert comp.outcome == "aborted" and "deck struck the vehicle during the climb-out" in comp.reason, comp.reason
    assert s["at_touchdown"]["verdict"] == "abort" and s["v_rel_z"] is None  # an abort has no landing metrics
    assert comp.touchdown.v_rel_z == pytest.approx(0.8, abs=0.05)


def test_the_pilot_ends_a_climb_out_at_once():
    comp, out, heights = abort_near_the_deck(pilot_takes_over=True)
    assert comp.outcome == "aborted" and "left GUIDED" in comp.reason
    assert 1.0 < heights[-1] < Companion.CLIMB_OUT_HEIGHT_M and not out.modes  # no hand-back fought over


def test_stale_vehicle_state_holds():
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(3.0)
    world.vehicle_alive = False
    for _ in range(12):
        world.t += 0.05
        comp.tick(world.t)
    assert any("vehicle state" in t for t in out.texts)


def test_pilot_mode_change_stops_commanding_at_once():
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(3.0)
    world.mode = 5  # the pilot switches to LOITER; the autopilot's next heartbeat says so
    world.feed(heartbeat(world.mode, world.armed))
    n = len(out.setpoints)
    world.run(1.0)
    assert len(out.setpoints) == n
    assert comp.outcome == "aborted" and "GUIDED" in comp.reason
    assert not out.modes  # it does not fight the pilot


class NanLaw(PidRel):
    def accel(self, k, dt_s):
        return np.full((1, 3), np.nan)


def test_non_finite_action_aborts_and_nothing_non_finite_is_sent():
    comp, out = make(law=NanLaw(1))
    world = World(comp)
    world.start()
    world.run(4.0)
    assert comp.outcome == "aborted" and "non-finite" in comp.reason
    assert all(np.all(np.isfinite(a)) for _, a in out.setpoints)


def test_non_finite_and_foreign_messages_are_rejected():
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(1.0)
    comp.on_message(Msg("LOCAL_POSITION_NED", time_boot_ms=1100, x=math.nan, y=0, z=0, vx=0, vy=0, vz=0), 1.1)
    comp.on_message(Msg("GLOBAL_POSITION_INT", sysid=42, lat=0, lon=0, alt=0, vx=0, vy=0, vz=0), 1.1)
    spoof = ship_msg(1.1, np.array([500.0, 0, 0]), np.zeros(3))  # the pad jumped 500 m
    comp.on_message(spoof, 1.1)
    s = comp.summary()
    assert s["messages"]["foreign"] == 1
    assert s["messages"]["rejected_vehicle"] >= 1 and s["messages"]["rejected_ship"] >= 1


def test_touchdown_ends_with_summary_and_disarm():
    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()
    world.run(3.0)
    assert comp.supervisor.phase == Phase.LANDING
    for _ in range(round((Companion.CONFIRM_S + 7.0) / 0.05)):  # onto the pad at 0.3 m/s, then stop on it
        world.veh[1] = np.array([0.0, 0.0, 0.3 if world.veh[0][2] < 0 else 0.0])
        world.veh[0] = np.minimum(world.veh[0] + world.veh[1] * 0.05, [np.inf, np.inf, 0.0])
        world.step()
        if comp.outcome:
            break
    s = comp.summary()
    assert s["outcome"] == "landed" and s["v_rel_z"] == pytest.approx(0.3, abs=0.02)
    assert s["at_touchdown"]["impact_from"] == "velocity jump"
    assert any(c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and p[0] == 0 for c, p in out.commands)
    assert np.allclose(out.setpoints[-1][1], 0.0)  # the persistent acceleration target cancelled
    # this autopilot never answers: pressed onto the deck, the disarm asked for every
    # DISARM_RETRY_S, and after CONFIRM_S the estimates' touchdown stands, unconfirmed
    assert s["touchdown_confirmed_by"] is None and s["disarm"]["refusals"] == 0
    assert s["disarm"]["requests"] == pytest.approx(Companion.CONFIRM_S / Companion.DISARM_RETRY_S, abs=1)
    assert out.velocities and np.allclose(out.velocities[-1][1], [0.0, 0.0, Companion.PRESS_M_S])
    assert any("unconfirmed" in t for t in out.texts)


def test_a_contact_that_does_not_hold_resumes_the_landing():
    """The estimates put the vehicle on the pad for one sample (the beacon's pad a few cm
    off), but then it is 0.4 m up and the autopilot still armed and airborne: no
    touchdown, the landing goes on (it used to end there, the vehicle left hovering over
    the deck), and a real contact later ends it."""
    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()
    world.run(3.0)
    assert comp.supervisor.phase == Phase.LANDING
    world.veh[0] = np.array([0.0, 0.0, 0.01])  # read as 1 cm into the deck
    world.step()
    world.veh[0] = np.array([0.0, 0.0, -0.4])
    world.run(0.6)
    assert comp.outcome is None and comp.supervisor.phase == Phase.LANDING
    first = comp.summary()
    assert first["safety_events"]["false_contact"] == 1
    (kept,) = first["contacts_not_held"]  # the contact as read, for a user to weigh
    assert kept["height_after_m"] == pytest.approx(0.4, abs=0.05) and kept["v_rel_z"] >= 0 and kept["ttc"] > 0
    sent = out.setpoints[-1][1]
    assert np.all(np.isfinite(sent)) and comp.commanding  # guiding again
    for _ in range(120):  # now down onto the pad for real, and the autopilot says landed
        world.veh[1] = np.array([0.0, 0.0, 0.3 if world.veh[0][2] < 0 else 0.0])
        world.veh[0] = np.minimum(world.veh[0] + world.veh[1] * 0.05, [np.inf, np.inf, 0.0])
        if world.veh[0][2] >= 0:
            world.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
        world.step()
        if comp.outcome:
            break
    s = comp.summary()
    assert s["outcome"] == "landed" and s["safety_events"]["false_contact"] == 1


def test_a_contact_the_autopilot_confirms_ends_the_landing_however_high_it_reads():
    """On the deck by the autopilot's landed state, but 0.3 m over the pad by the beacon
    (its fix off): the autopilot's word stands, the landing ends."""
    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()
    world.run(3.0)
    world.veh[0] = np.array([0.0, 0.0, 0.01])
    world.step()
    world.veh[0] = np.array([0.0, 0.0, -0.3])
    world.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
    world.run(1.0)
    s = comp.summary()
    assert s["outcome"] in ("landed", "crashed") and s["safety_events"]["false_contact"] == 0


def test_an_accepted_disarm_confirms_a_contact():
    """The disarm sent at the contact is acknowledged as accepted (ArduPilot and PX4 refuse
    it in flight): the landing ends, though the beacon's pad reads 0.3 m under the vehicle;
    a refused one confirms nothing."""
    for result, ends in ((mavlink.MAV_RESULT_ACCEPTED, True), (mavlink.MAV_RESULT_FAILED, False)):
        comp, out = make(approach_height_m=1.0)
        world = World(comp, veh_pos=(0.0, 0.0, -1.0))
        world.start()
        world.run(3.0)
        world.veh[0] = np.array([0.0, 0.0, 0.01])
        while not any(c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM for c, _ in out.commands):
            world.step()  # the contact, and the companion's disarm
        world.feed(Msg("COMMAND_ACK", command=mavlink.MAV_CMD_COMPONENT_ARM_DISARM, result=result))
        world.veh[0] = np.array([0.0, 0.0, -0.3])
        world.run(0.6)
        assert (comp.outcome in ("landed", "crashed")) is ends
        assert comp.summary()["safety_events"]["false_contact"] == (0 if ends else 1)


def on_the_pad_answering_disarms(accept_from: int | None, seconds: float):
    """A contact, the vehicle then still on the pad, and an autopilot whose land detector
    refuses the disarms (MAV_RESULT_FAILED, as ArduPilot and PX4 in flight) before the
    ``accept_from``-th (1-based; None: refuses them all), which it accepts."""
    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()
    world.run(3.0)
    world.veh[0], world.veh[1] = np.array([0.0, 0.0, 0.0]), np.zeros(3)
    answered = 0
    end = world.t + seconds
    while world.t < end and comp.outcome is None:
        world.step()
        disarms = [c for c, p in out.commands if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and p[0] == 0]
        for n in range(answered + 1, len(disarms) + 1):
            accepted = accept_from is not None and n >= accept_from
            result = mavlink.MAV_RESULT_ACCEPTED if accepted else mavlink.MAV_RESULT_FAILED
            world.feed(Msg("COMMAND_ACK", command=mavlink.MAV_CMD_COMPONENT_ARM_DISARM, result=result))
            if accepted:
                world.armed = False
        answered = len(disarms)
    return comp, out, world


def test_disarms_refused_by_the_land_detector_are_retried_until_accepted():
    """Refused for the land detector's first second (not evidence of flight: every real
    autopilot does that on the ground), the disarm is asked for again every DISARM_RETRY_S
    while the vehicle is pressed onto the deck; the third is accepted and confirms it."""
    comp, out, world = on_the_pad_answering_disarms(accept_from=3, seconds=Companion.CONFIRM_S + 1.0)
    s = comp.summary()
    assert s["outcome"] == "landed" and s["touchdown_confirmed_by"] == "disarm accepted"
    assert s["disarm"] == {"requests": 3, "refusals": 2}
    assert s["safety_events"]["false_contact"] == 0
    presses = [v for _, v in out.velocities]
    assert presses and all(v[2] == pytest.approx(Companion.PRESS_M_S) for v in presses)  # the deck is still


def test_the_press_ignores_a_stale_beacons_deck_velocity():
    """The beacon goes silent at the contact with the deck rising at 1 m/s: projected on,
    its velocity would make the press a climb of 0.7 m/s away from the deck; the press
    stays a plain descent of PRESS_M_S."""
    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()
    world.run(3.0)
    world.pad[1] = np.array([0.0, 0.0, -1.0])  # the deck rising
    world.veh[0], world.veh[1] = world.pad[0].copy(), world.pad[1].copy()
    world.run(0.2)
    assert comp.supervisor.phase == Phase.TOUCHDOWN
    world.ship_alive = False
    world.run(1.5)
    late = [v for _, v in out.velocities[-5:]]
    assert late and all(v[2] == pytest.approx(Companion.PRESS_M_S) for v in late)


def test_the_press_follows_the_deck_one_round_trip_on():
    """On a 0.2 s round trip, the vehicle down on a heaving deck (1 m, 4.2 s) as it rises
    at 1 m/s and slows at 1.7 m/s^2: the press's vertical target is the deck's velocity
    0.2 s on plus PRESS_M_S, not the beacon's (a climb about 0.3 m/s faster than the deck
    by the time it is flown, which lifted a vehicle off the deck in the SITL)."""
    amp, w = 1.0, 1.5
    contact = (math.pi + math.acos(2.0 / 3.0)) / w  # rising at 1 m/s, slowing at 1.68 m/s^2

    def deck(t):
        return np.array([0.0, 0.0, amp * math.sin(w * t)]), np.array([0.0, 0.0, amp * w * math.cos(w * t)])

    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()

    def step(over_m):
        world.pad = list(deck(world.t + 0.05))
        world.veh[0], world.veh[1] = world.pad[0] - np.array([0.0, 0.0, over_m]), world.pad[1].copy()
        world.step()

    while world.t < 1.0:
        step(1.0)
    sent = out.timesyncs[-1]
    comp.on_message(Msg("TIMESYNC", tc1=123, ts1=sent), sent / 1e9 + 0.2)  # echoed 0.2 s later
    assert comp.round_trip.estimate_s() == pytest.approx(0.2, abs=1e-6)
    while world.t < contact + 2 * math.pi / w - 1.0:  # a heave period over the deck, landing
        step(1.0)
    assert comp.supervisor.phase == Phase.LANDING
    contact += 2 * math.pi / w
    while world.t < contact:
        step(0.2)
    while not out.velocities:  # carried by the deck
        step(0.0)
    _, vel_then = deck(world.t + 0.2)  # when the target is flown
    assert vel_then[2] < -0.2  # still rising
    assert out.velocities[-1][1][2] == pytest.approx(vel_then[2] + Companion.PRESS_M_S, abs=0.1)


def test_a_pilot_taking_the_vehicle_during_the_touchdown_ends_it_at_once():
    comp, out, world = on_the_pad_answering_disarms(None, 1.0)
    assert comp.supervisor.phase == Phase.TOUCHDOWN
    world.mode = COPTER_MODES["LOITER"]
    world.feed(heartbeat(world.mode, world.armed))
    n = len(out.commands)
    world.run(2.0)
    assert comp.outcome == "aborted" and "during the touchdown" in comp.reason
    assert len(out.commands) == n  # no more disarms sent to the pilot's vehicle


def test_a_disarm_ack_for_someone_else_confirms_nothing():
    """A ground station's accepted disarm (addressed to it) is not the companion's."""
    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()
    world.run(3.0)
    world.veh[0], world.veh[1] = np.array([0.0, 0.0, 0.0]), np.zeros(3)
    world.run(0.2)
    assert comp.supervisor.phase == Phase.TOUCHDOWN
    gcs_ack = Msg(
        "COMMAND_ACK",
        command=mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
        result=mavlink.MAV_RESULT_ACCEPTED,
        target_system=255,
        target_component=mavlink.MAV_COMP_ID_MISSIONPLANNER,
    )
    world.feed(gcs_ack)
    assert comp.confirmation() is None and comp.disarm["refusals"] == 0


def test_an_unconfirmed_contact_that_stays_down_stands_after_confirm_s():
    """No word from the autopilot, or only refusals: the vehicle pressed onto the pad stays
    there, so after CONFIRM_S the estimates' touchdown stands, reported unconfirmed with the
    refusals counted (a refusal alone does not make the contact false); before, it waits."""
    for answers in (False, True):
        if answers:
            comp, out, world = on_the_pad_answering_disarms(None, Companion.CONFIRM_S - 0.3)
        else:
            comp, out = make(approach_height_m=1.0)
            world = World(comp, veh_pos=(0.0, 0.0, -1.0))
            world.start()
            world.run(3.0)
            world.veh[0], world.veh[1] = np.array([0.0, 0.0, 0.0]), np.zeros(3)
            world.run(Companion.CONFIRM_S - 0.3)
        assert comp.outcome is None and comp.supervisor.phase == Phase.TOUCHDOWN
        world.run(0.6)  # no answers to the disarms sent now: they changed nothing above
        s = comp.summary()
        assert s["outcome"] == "landed" and s["touchdown_confirmed_by"] is None
        assert s["safety_events"]["false_contact"] == 0
        sent = s["disarm"]["requests"]
        assert sent >= Companion.CONFIRM_S / Companion.DISARM_RETRY_S
        assert s["disarm"]["refusals"] == (sent - 1 if answers else 0)
        assert any("unconfirmed" in t for t in out.texts) and "unconfirmed" in s["reason"]
        assert out.modes[-1] == COPTER_MODES["LAND"]  # handed to the autopilot's LAND, not left armed


def test_vehicle_clock_ignores_arrival_jitter_and_measures_the_rate():
    from companion.estimator import VehicleClock

    rng = np.random.default_rng(0)
    clock = VehicleClock(speedup=50.0)  # the SITL says 50x but only manages 40x
    for k in range(3000):  # 60 s of vehicle time, 1.5 s of wall time
        boot = 0.02 * k  # a message every 20 ms of vehicle time
        arrival = boot / 40.0 + rng.exponential(0.002)  # wall seconds, delayed 0-10 ms
        clock.sync(boot, arrival)
    assert clock.rate == pytest.approx(40.0, rel=0.02)
    mono = 2999 * 0.02 / 40.0 + 0.001
    assert clock.now(mono) == pytest.approx(2999 * 0.02 + 0.04, abs=0.03)  # jitter x 40 would be 0.4 s


def vehicle_stream(pace, wall_s, rng, jitter_s=0.001):
    """(stamp, arrival) of a 20 Hz tick of three vehicle messages from a SITL whose pace
    (vehicle seconds per wall second) is ``pace(wall)``, over ``wall_s`` wall seconds."""
    boot = wall = 0.0
    while wall < wall_s:
        for _ in range(3):
            yield boot, wall + rng.exponential(jitter_s)
        wall += 0.05 / pace(wall)
        boot += 0.05


def ages_read(clock, stream):
    """(arrival, age of the newest state just before it) over a stream of (stamp, arrival)."""
    ages, newest = [], -math.inf
    for boot, arrival in stream:
        if clock.synced:
            ages.append((arrival, clock.now(arrival) - newest))
        clock.sync(boot, arrival)
        newest = max(newest, boot)
    return ages


def test_vehicle_clock_follows_a_sitl_that_slows_down():
    """A SITL at 10x whose CPU is taken (CI's two cores) runs at 5x from one moment on: the
    clock must follow its pace, or each fresh message reads as stale and the companion holds,
    then aborts (seen: "vehicle state 1.51 s old; ship beacon 1.51 s old")."""
    from companion.estimator import VehicleClock

    clock = VehicleClock(speedup=10.0)
    ages = ages_read(clock, vehicle_stream(lambda w: 10.0 if w < 3.0 else 5.0, 6.0, np.random.default_rng(2)))
    assert clock.rate == pytest.approx(5.0, rel=0.03)
    # The first gaps at the new pace read up to twice as long (0.1 s for 0.05 s), then the
    # fit follows: never near the near-deck stale limit of 0.3 s.
    assert max(age for wall, age in ages if wall > 3.0) < 0.25
    assert max(age for wall, age in ages if wall > 3.5) < 0.1


def test_vehicle_clock_after_a_stall_of_the_sitl():
    """The SITL stops for 0.15 s of wall time (1.5 s at 10x) and then catches up in a burst:
    the state is stale during the stall (a real outage, as the vehicle sees it), and fresh
    again once the burst is in, without the clock running ahead afterwards."""
    from companion.estimator import VehicleClock

    def burst():  # each 20 Hz tick due at 10x; none sent in 2.0-2.15 s, then the backlog
        rng = np.random.default_rng(3)
        for k in range(800):
            due = 0.005 * k
            sent = max(due, 2.15 + 0.0001 * (k - 400)) if due >= 2.0 else due
            for _ in range(3):
                yield 0.05 * k, sent + rng.exponential(0.001)

    clock = VehicleClock(speedup=10.0)
    ages = ages_read(clock, burst())
    assert max(age for _, age in ages) > 1.0  # the stall was seen
    assert max(age for wall, age in ages if wall > 2.6) < 0.2
    assert clock.rate == pytest.approx(10.0, rel=0.03)


def test_beacon_stamps_mapped_onto_vehicle_time():
    from companion.estimator import ClockOffset

    rng = np.random.default_rng(1)
    off = ClockOffset()
    errors = []
    for k in range(200):
        stamp = 100.0 + 0.1 * k  # the beacon's own clock: 100 s ahead
        arrival = 0.1 * k + rng.exponential(0.05)
        errors.append(off.to_local(stamp, arrival) - 0.1 * k)
    assert max(abs(e) for e in errors[50:]) < 0.02


def test_a_burst_of_beacon_fixes_is_not_taken_for_garbage():
    """A fix before the EKF origin is known is ignored, not rejected. Fixes that were 0.3 s
    late, then a burst whose last one comes on time: each of the burst is a new least
    delay, so each maps onto "now". The burst's fixes that add no
    instant of their own are dropped and counted as such, not as rejected jumps; the
    next fix maps on its own time again; and a fix older than the one before is rejected."""
    comp, out = make()
    world = World(comp)
    world.feed(heartbeat())  # no GPS_GLOBAL_ORIGIN yet: nowhere to put a fix, and no fault either
    world.ship_alive = False
    world.run(1.0)  # the vehicle clock settles on its rate
    comp.on_message(ship_msg(world.t, world.pad[0], world.pad[1]), world.t)
    assert comp.ship.rejected == 0 and comp.ship.last is None
    world.start()
    assert comp.clock.settled

    def fix(raw_s, at_s):
        comp.on_message(ship_msg(raw_s, world.pad[0], world.pad[1]), at_s)

    for _ in range(20):
        fix(world.t - 0.3, world.t)  # 0.3 s late
        world.step(0.05)
        world.step(0.05)
    t = world.t
    for lag in (0.2, 0.1, 0.0):  # a burst, all read now
        fix(t - lag, t)
    assert comp.ship.rejected == 0 and comp.counts["beacon_burst_dropped"] == 2
    assert comp.ship.last.t_s == pytest.approx(t)
    world.step(0.05)
    world.step(0.05)
    fix(world.t, world.t)  # on time: its own instant
    assert comp.ship.rejected == 0 and comp.ship.last.t_s == pytest.approx(world.t)
    fix(world.t - 1.0, world.t)  # older than the one before: a stray
    assert comp.ship.rejected == 1


def test_hold_is_a_velocity_target_that_stops_or_climbs_away_from_the_deck():
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(3.0)
    world.veh[1] = np.array([0.3, 0.0, 1.2])  # descending fast when the beacon goes
    world.pad[1] = np.array([0.4, -0.2, 0.0])  # the ship under way
    world.run(0.2)
    world.ship_alive = False
    world.run(1.0)
    assert comp.supervisor.events["hold"] > 0 and out.velocities
    _, vel = out.velocities[-1]
    # follows the pad's last horizontal velocity, stops the descent (10 m up: no climb)
    assert vel == pytest.approx([0.4, -0.2, 0.0], abs=0.011)
    # near the deck, with the vehicle's state stale too: still a climb, at 1 m/s plus the
    # deck's rise at its last fix
    comp2, out2 = make(approach_height_m=1.5)
    world2 = World(comp2, veh_pos=(0.0, 0.0, -1.5))
    world2.start()
    world2.pad[1] = np.array([0.0, 0.0, -0.4])  # deck rising at its last fix
    world2.run(2.0)
    world2.vehicle_alive = world2.ship_alive = False
    n_before = len(out2.velocities)
    for _ in range(12):
        world2.t += 0.05
        comp2.tick(world2.t)
    assert len(out2.velocities) > n_before
    _, vel = out2.velocities[-1]
    assert vel[2] == pytest.approx(-1.4, abs=0.02)
    assert all(np.all(np.isfinite(v)) for _, v in out2.velocities)


def test_a_hold_keeps_clear_of_the_decks_recent_top_not_of_its_last_fix():
    """The beacon goes silent with the deck in its trough, 2 m below where it was 6 s
    before: a vehicle 3 m over the last fix is only 1 m over the crest the deck comes
    back to, so the hold climbs."""
    comp, out = make(approach_height_m=3.0)
    world = World(comp, veh_pos=(0.0, 0.0, -3.0))
    world.start()
    world.run(2.0)
    world.pad[0] = np.array([0.0, 0.0, 2.0])  # the trough
    world.veh[0] = np.array([0.0, 0.0, -1.0])
    world.run(1.0)
    assert comp.ship.last.pos_ned_m[2] == pytest.approx(2.0, abs=0.01)
    assert comp.ship.deck_top_d_m() == pytest.approx(0.0, abs=0.01)
    world.ship_alive = False
    world.run(1.0)
    assert comp.supervisor.events["hold"] > 0 and out.velocities
    assert out.velocities[-1][1][2] <= -Companion.HOLD_CLIMB_M_S  # up: the old hold, 3 m over the fix, stopped


def test_a_long_beacon_outage_over_a_rising_deck_is_not_taken_for_a_contact():
    """The last fix has the deck rising at 0.5 m/s: extrapolated over a 10 s outage the
    pad would be 5 m up, through the vehicle. Without a fresh beacon only the autopilot's
    word is a touchdown: the companion holds on."""
    comp, out, world = descending()
    world.veh[0] = np.array([0.0, 0.0, -4.0])
    world.pad[1] = np.array([0.0, 0.0, -0.5])
    world.run(0.5)
    world.ship_alive = False
    world.run(10.0)
    assert comp.touchdown is None and comp.outcome is None and comp.supervisor.phase == Phase.LANDING
    assert comp.supervisor.events["abort"] == 0


def test_guid_timeout_is_set_until_the_autopilot_confirms_it():
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(0.2)
    assert out.params == [("GUID_TIMEOUT", 0.3)]
    world.run(1.0)  # no echo: sent again after a second
    assert len(out.params) == 2
    comp.on_message(Msg("PARAM_VALUE", param_id="GUID_TIMEOUT", param_value=0.30000001192), world.t)
    world.run(2.0)
    assert len(out.params) == 2 and comp.summary()["guid_timeout_s"] == pytest.approx(0.3)
    comp3, out3 = make()  # an autopilot that never echoes it (PX4): five tries, then flown anyway
    world3 = World(comp3)
    world3.start()
    world3.run(12.0)
    assert len(out3.params) == 5 and comp3.supervisor.phase == Phase.LANDING
    assert any("GUID_TIMEOUT not confirmed" in t for t in out3.texts)
    comp2, out2 = make(guid_timeout_s=None)  # leave the autopilot's value alone
    World(comp2).start()
    comp2.tick(0.1)
    assert out2.params == [] and comp2.summary()["guid_timeout_s"] is None


def _flown_and_taken_back(**world_params):
    """A companion that set GUID_TIMEOUT (echoed) and flew, then the pilot's LOITER."""
    comp, out = make()
    world = World(comp)
    world.params.update(world_params)
    world.start()
    world.run(0.2)
    if out.params:
        comp.on_message(Msg("PARAM_VALUE", param_id="GUID_TIMEOUT", param_value=out.params[-1][1]), world.t)
    world.run(2.8)
    assert comp.supervisor.phase == Phase.LANDING and comp.outcome is None
    world.mode = COPTER_MODES["LOITER"]
    world.feed(heartbeat(world.mode, world.armed))
    world.run(0.1)
    assert comp.outcome == "aborted"
    world.run(0.1)  # the tick after the end
    return comp, out, world


def test_the_setpoint_timeout_is_put_back_at_the_end():
    """ArduPilot stores a PARAM_SET: GUID_TIMEOUT is read before it is set, and its old
    value asked for again after the flight, every half second until the autopilot echoes
    it, for 3 s; the process runs on meanwhile (winding_up). Unread, it is not put back;
    already at ours, nothing is set."""
    comp, out, world = _flown_and_taken_back()
    assert out.reads == ["GUID_TIMEOUT"] and out.params[0] == ("GUID_TIMEOUT", 0.3)
    assert comp.summary()["guid_timeout_before_s"] == 3.0 and comp.winding_up
    assert out.params[-1] == ("GUID_TIMEOUT", 3.0)
    world.run(1.0)  # no echo yet: asked again each half second
    assert out.params[1:] == [("GUID_TIMEOUT", 3.0)] * 3 and comp.winding_up
    comp.on_message(Msg("PARAM_VALUE", param_id="GUID_TIMEOUT", param_value=3.0), world.t)
    world.run(1.0)
    assert len(out.params) == 4 and not comp.winding_up
    assert comp.summary()["guid_timeout_restore"] == {
        "param": "GUID_TIMEOUT",
        "value": 3.0,
        "requests": 3,
        "confirmed": True,
    }
    comp, out, world = _flown_and_taken_back()  # never echoed: given up after 3 s, the pilot told
    world.run(2.8)
    assert comp.winding_up
    world.run(0.4)
    assert not comp.winding_up and comp.summary()["guid_timeout_restore"]["confirmed"] is False
    assert len(out.params) == 1 + 6 and any("GUID_TIMEOUT left at 0.3 s, was 3" in t for t in out.texts)
    comp, out, world = _flown_and_taken_back(GUID_TIMEOUT=0.3)  # left at ours by an earlier flight
    assert out.params == [] and comp.summary()["guid_timeout_s"] == 0.3 and not comp.winding_up
    comp, out = make()  # an autopilot that does not answer the read: set after a second, not put back
    world = World(comp)
    world.params = {}
    comp.on_message(Msg("PARAM_VALUE", param_id="GUID_TIMEOUT", param_value=7.0), world.t)  # before the read
    world.start()
    comp.tick(world.t)
    assert out.reads == ["GUID_TIMEOUT"]
    for garbage in (math.nan, math.inf, -1.0, 1e30):  # never a value to put back
        comp.on_message(Msg("PARAM_VALUE", param_id="GUID_TIMEOUT", param_value=garbage), world.t)
    world.run(1.4)  # asked again each half second
    assert out.reads == ["GUID_TIMEOUT"] * 3 and out.params == []
    world.run(0.2)
    assert out.params == [("GUID_TIMEOUT", 0.3)] and any("not read: not restored" in t for t in out.texts)
    comp.on_message(Msg("PARAM_VALUE", param_id="GUID_TIMEOUT", param_value=0.3), world.t)  # its echo
    assert comp.summary()["guid_timeout_before_s"] is None  # ours, never taken for the value before
    world.run(2.0)
    world.mode = COPTER_MODES["LOITER"]
    world.feed(heartbeat(world.mode, world.armed))
    world.run(1.0)
    assert comp.outcome == "aborted" and not comp.winding_up and out.params == [("GUID_TIMEOUT", 0.3)]


def test_the_setpoint_timeout_is_put_back_though_never_echoed_and_when_stopped():
    """A set that was never echoed may still be held (and stored): it is put back too. Stopped
    before the end (a signal, the time limit), one last request goes out, unless the vehicle
    is still ours: under our command the short timeout is the safe one."""
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(3.0)
    assert out.params[0] == ("GUID_TIMEOUT", 0.3) and comp.summary()["guid_timeout_s"] is None  # no echo
    world.mode = COPTER_MODES["LOITER"]
    world.feed(heartbeat(world.mode, world.armed))
    world.run(0.3)
    assert out.params[-1] == ("GUID_TIMEOUT", 3.0) and comp.winding_up
    comp, out = make()  # stopped mid-flight: nothing sent, the pilot told
    world = World(comp)
    world.start()
    world.run(3.0)
    n = len(out.params)
    comp.give_up_restore()
    assert len(out.params) == n and any("GUID_TIMEOUT left at 0.3 s, was 3" in t for t in out.texts)
    comp, out = make()  # stopped once the vehicle is not ours: one last request
    world = World(comp)
    world.start()
    world.run(3.0)
    world.mode = COPTER_MODES["LOITER"]
    world.feed(heartbeat(world.mode, world.armed))
    comp.give_up_restore()  # before any tick after the end
    assert out.params[-1] == ("GUID_TIMEOUT", 3.0) and not comp.winding_up
    assert comp.summary()["guid_timeout_restore"] == {
        "param": "GUID_TIMEOUT",
        "value": 3.0,
        "requests": 1,
        "confirmed": False,
    }


def test_round_trip_from_timesync_echoes():
    from companion.estimator import RoundTrip

    rt = RoundTrip()
    assert rt.estimate_s() is None
    for k in range(5):
        ts1 = rt.request(10.0 + k)
        assert rt.on_reply(ts1, 10.0 + k + 0.01 * (k + 1), rate=10.0)  # wall 10-50 ms at speed-up 10
    assert rt.estimate_s() == pytest.approx(0.3)  # the median, in vehicle seconds
    assert not rt.on_reply(12345, 20.0, 10.0)  # not one of ours
    ts1 = rt.request(30.0)
    assert rt.on_reply(ts1, 30.01, 1.0) and not rt.on_reply(ts1, 30.02, 1.0)  # each echo once


class RecordingLaw(PidRel):
    def __init__(self):
        super().__init__(1)
        self.seen = []

    def accel(self, k, dt_s):
        self.seen.append(k)
        return super().accel(k, dt_s)


def test_guidance_is_flown_one_round_trip_ahead():
    law = RecordingLaw()
    comp, out = make(law=law, latency_lead=1.0)
    world = World(comp)
    world.start()
    world.veh[1] = np.array([0.0, 0.0, 0.5])  # descending at 0.5 m/s
    world.run(1.0)
    assert out.timesyncs  # asked once the vehicle's heartbeat was in
    sent = out.timesyncs[-1]
    comp.on_message(Msg("TIMESYNC", tc1=123, ts1=sent), sent / 1e9 + 0.2)  # echoed 0.2 s later (speed-up 1)
    lead = comp.lead_s()
    assert lead == pytest.approx(0.2, abs=1e-6)
    world.run(3.0)
    assert comp.supervisor.phase == Phase.LANDING and law.seen
    now = comp.clock.now(world.t)
    ahead, k_now = comp.predicted(comp.kinematics(now), now), comp.kinematics(now + lead)
    np.testing.assert_allclose(ahead.vehicle_pos_ned_m, k_now.vehicle_pos_ned_m)
    np.testing.assert_allclose(ahead.pad_pos_ned_m, k_now.pad_pos_ned_m)
    # and that is what the law was shown: 0.5 m/s * lead lower than the state at the tick
    at_tick = comp.kinematics(now).vehicle_pos_ned_m[0, 2]
    assert law.seen[-1].vehicle_pos_ned_m[0, 2] == pytest.approx(at_tick + 0.5 * lead, abs=0.03)
    assert comp.summary()["round_trip_s"] == pytest.approx(lead)
    off, _ = make(latency_lead=0.0)  # measured, not used
    off.round_trip = comp.round_trip
    assert off.lead_s() == 0.0 and off.summary()["round_trip_s"] == pytest.approx(lead)
    half, _ = make(latency_lead=0.5)  # the downlink's share of a symmetric link
    half.round_trip = comp.round_trip
    assert half.lead_s() == pytest.approx(0.5 * lead) and half.summary()["lead_s"] == pytest.approx(0.5 * lead)
    capped, _ = make(latency_lead=1.0, max_lead_s=0.05)
    capped.round_trip = comp.round_trip
    assert capped.lead_s() == pytest.approx(0.05)


@pytest.mark.parametrize("bad", [{"latency_lead": 1.5}, {"latency_lead": -0.1}, {"max_lead_s": -1.0}])
def test_latency_lead_settings_out_of_range_are_refused(tmp_path, bad):
    from companion.cli import load_config

    path = tmp_path / "companion.yaml"
    path.write_text("".join(f"{k}: {v}\n" for k, v in bad.items()))
    with pytest.raises(ValueError, match=f"{path}.*{next(iter(bad))}"):
        load_config(path, {})


def test_the_command_line_refuses_an_unknown_hand_back_mode_before_connecting(capsys):
    """A typo in --handback-mode used to be a KeyError at the hand-back, mid-abort: now one
    clear error and exit 2 at start-up (nothing is connected: the port is never opened)."""
    from companion import cli

    rc = cli.main(["--connect", "udp:127.0.0.1:1", "--handback-mode", "ACRO", "--quiet", "--engage"])
    assert rc == 2 and "handback_mode" in capsys.readouterr().err


def test_the_command_line_refuses_a_crest_policy_at_another_guidance_rate(tmp_path, capsys):
    """A deck_crest layout fits pad positions 0.1 s apart, as the env fed them in training:
    guidance at 20 Hz would feed it other samples. One clear error at start-up, exit 2."""
    from companion import cli
    from companion.observation import get_layout
    from companion.policy import Policy, save_policy

    size = get_layout("deckcrestt29-v1").size
    rng = np.random.default_rng(0)
    w, b = (rng.normal(size=(8, size)), rng.normal(size=(3, 8))), (np.zeros(8), np.zeros(3))
    path = save_policy(
        tmp_path / "crest.npz", Policy("deckcrestt29-v1", "tanh", w, b, np.zeros(size), np.ones(size), 10.0, 1e-8)
    )
    rc = cli.main(["--connect", "udp:127.0.0.1:1", "--policy", str(path), "--rate", "20", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "deckcrestt29-v1" in err and "--rate 10" in err


def test_stale_limits_tighten_near_the_deck():
    from companion.supervisor import Supervisor

    sup = Supervisor(Limits())
    sup.enter(Phase.LANDING, 0.0)
    far, near = np.array([0.0, 0.0, -5.0]), np.array([0.0, 0.0, -1.0])
    assert sup.check(1.0, 0.4, 0.1, True, far).verdict == Verdict.OK
    assert sup.check(1.1, 0.4, 0.1, True, near).verdict == Verdict.HOLD  # 0.4 s > 0.3 s near the deck
    assert sup.check(1.2, 0.1, 0.5, True, far).verdict == Verdict.OK
    assert sup.check(1.3, 0.1, 0.5, True, near).verdict == Verdict.HOLD  # 0.5 s > 0.45 s
    assert sup.check(1.4, 0.1, 0.1, True, near).verdict == Verdict.OK  # a lost fix or two: on at once


def test_after_a_long_beacon_outage_the_landing_waits_for_the_decks_history():
    """Stale for resume_wait_outage_s or more: fresh again, still a hold for
    resume_after_s (the 4 s heave history refilled from real fixes), then on."""
    from companion.supervisor import Supervisor

    lim = Limits()
    sup = Supervisor(lim)
    sup.enter(Phase.LANDING, 0.0)
    near = np.array([0.0, 0.0, -1.0])
    t = 1.0
    while t < 1.0 + lim.resume_wait_outage_s + 0.05:
        assert sup.check(t, 0.1, 0.5 + (t - 1.0), True, near).verdict == Verdict.HOLD
        t += 0.1
    back = sup.check(t, 0.1, 0.1, True, near)
    assert back.verdict == Verdict.HOLD and "resuming" in back.reason
    assert sup.check(t + lim.resume_after_s - 0.1, 0.1, 0.1, True, near).verdict == Verdict.HOLD
    assert sup.check(t + lim.resume_after_s, 0.1, 0.1, True, near).verdict == Verdict.OK
    assert sup.events["abort"] == 0


def test_the_vehicle_lost_aborts_sooner_than_the_beacon_lost():
    """The hold waits out a beacon outage for ``ship_abort_after_s``; blind to its own
    vehicle the companion aborts after ``abort_after_s``, whenever the beacon went."""
    from companion.supervisor import Supervisor

    lim = Limits()
    sup = Supervisor(lim)
    sup.enter(Phase.LANDING, 0.0)
    far = np.array([0.0, 0.0, -5.0])
    assert sup.check(1.0, 0.1, 1.0, True, far).verdict == Verdict.HOLD
    assert sup.check(1.0 + lim.ship_abort_after_s - 0.1, 0.1, 9.0, True, far).verdict == Verdict.HOLD
    lost = sup.check(1.0 + lim.ship_abort_after_s, 0.1, 9.0, True, far)
    assert lost.verdict == Verdict.ABORT and "ship beacon" in lost.reason
    sup = Supervisor(lim)
    sup.enter(Phase.LANDING, 0.0)
    assert sup.check(1.0, 0.1, 1.0, True, far).verdict == Verdict.HOLD  # the beacon first
    assert sup.check(5.0, 1.0, 5.0, True, far).verdict == Verdict.HOLD  # then the vehicle: its own 2 s
    assert sup.check(5.0 + lim.abort_after_s - 0.1, 3.0, 7.0, True, far).verdict == Verdict.HOLD
    assert sup.check(5.0 + lim.abort_after_s, 3.0, 7.0, True, far).verdict == Verdict.ABORT
    assert sup.events["stale_vehicle"] == 1 and sup.events["stale_ship"] == 1


def test_ship_prediction_stops_extrapolating_the_acceleration():
    from companion.estimator import ShipEstimator

    ship = ShipEstimator()
    ship.set_origin(*ORIGIN)
    for i in range(16):  # pad accelerating down at 2 m/s^2 for 1.5 s
        t, vz = 0.1 * i, 0.2 * i
        m = ship_msg(t, np.array([0.0, 0.0, t * t]), np.array([0.0, 0.0, vz]))
        ship.on_global_position(t, m.lat / 1e7, m.lon / 1e7, m.alt / 1000, (0, 0, vz))
    assert ship.last.acc_ned_m_s2[2] == pytest.approx(2.0, abs=0.05)
    far = ship.state(4.5)
    assert far.vel_ned_m_s[2] == pytest.approx(3.0 + 2.0 * 0.3, abs=0.05)  # not 3 + 2 * 3
    assert np.all(far.acc_ned_m_s2 == 0)


def test_heave_history_from_few_fixes_and_after_a_track_reset():
    """Before 4 s of fixes exist the oldest fix stands in for the older lags; a track
    that is replaced (reacquired) forgets the old fixes."""
    from companion.estimator import ShipEstimator

    ship = ShipEstimator()
    assert ship.heave_history(0.0) is None
    ship.set_origin(*ORIGIN)
    for i in range(11):  # 1 s of a deck rising (down falling) at 0.5 m/s
        t, d = 0.1 * i, -0.05 * i
        ship.on_global_position(t, *pymap3d.ned2geodetic(0.0, 0.0, d, *ORIGIN), (0, 0, -0.5))
    hist = ship.heave_history(1.0)
    np.testing.assert_allclose(hist, [0.25] + [0.5] * 7, atol=1e-3)  # 0.5 s ago, then the first fix
    far = (0.0, 0.0, -500.0)
    for k in range(ship.REACQUIRE_FIXES):  # a consistent new track 500 m up: the old was wrong
        ship.on_global_position(1.1 + 0.1 * k, *pymap3d.ned2geodetic(*far, *ORIGIN), (0, 0, 0))
    np.testing.assert_allclose(ship.heave_history(1.1 + 0.1 * (ship.REACQUIRE_FIXES - 1)), 0.0, atol=1e-3)


def test_the_watched_deck_runs_on_into_the_live_one_without_a_step():
    """Fixes every 0.1 s of a deck rising at 0.5 m/s, the companion's tick 0.06 s after the
    last: the track's samples lie on the deck, its newest the pad as the guidance is given it
    (``state``, predicted from the last fix), not the last fix held (3 cm low)."""
    from companion.estimator import ShipEstimator

    ship = ShipEstimator()
    ship.set_origin(*ORIGIN)
    for i in range(51):
        t = 0.1 * i
        ship.on_global_position(t, *pymap3d.ned2geodetic(0.0, 0.0, -0.5 * t, *ORIGIN), (0, 0, -0.5))
    now = 5.06
    track = ship.deck_up_track(now, 2.0, 0.1)
    assert len(track) == 21
    np.testing.assert_allclose(track, 0.5 * (now - 0.1 * np.arange(20, -1, -1)), atol=2e-3)
    assert track[-1] == pytest.approx(-ship.state(now).pos_ned_m[2], abs=1e-9)


def test_the_dock_is_fed_the_deck_on_its_own_grid_not_at_the_ticks_times():
    """Ticks 0-9 ms late or early around a 0.1 s grid, a sea-like deck (0.5 m at 0.7 rad/s)
    in fixes every 0.1 s: the deck dock is given the beacon's track at its grid's times, not
    the pad at the ticks' (the follow plan's predictor cannot take that jitter). A tick a
    whole step late starts the grid anew."""
    from companion.docking import WaveDockV5
    from companion.estimator import ShipEstimator

    out = Outbox()
    comp = Companion(CompanionConfig(guidance="pid-rel"), PidRel(1), out)
    comp.dock, comp.ship = WaveDockV5(1), ShipEstimator()
    comp.ship.set_origin(*ORIGIN)
    deck = lambda t: 0.5 * np.sin(0.7 * t)  # noqa: E731  up, m
    fed, times = [], []
    jitter = np.random.default_rng(0).uniform(-0.009, 0.009, 60)
    for i in range(300):
        t = 0.02 * i
        if i % 5 == 0:  # a fix every 0.1 s
            comp.ship.on_global_position(
                t, *pymap3d.ned2geodetic(0.0, 0.0, -deck(t), *ORIGIN), (0, 0, -0.35 * np.cos(0.7 * t))
            )
        if i % 5 == 2 and i >= 100:  # a tick 0.04 s after each fix, jittered
            now = t + jitter[(i - 100) // 5]
            comp._feed_dock(now)
            fed.append(float(comp.dock._fed[0]))
            times.append(comp._dock_grid_s)
    steps = np.diff(times)
    np.testing.assert_allclose(steps, 0.1, atol=1e-9)
    np.testing.assert_allclose(fed, deck(np.array(times)), atol=1e-3)
    comp._feed_dock(times[-1] + 0.25)  # a late tick: the grid starts there
    assert comp._dock_grid_s == pytest.approx(times[-1] + 0.25)


def test_approach_floor_and_time_limit_abort():
    from companion.supervisor import Supervisor

    sup = Supervisor(Limits())
    sup.enter(Phase.APPROACH, 0.0)
    assert sup.check(1.0, 0.1, 0.1, True, np.array([0.0, 0.0, -6.0])).verdict == Verdict.OK
    low = sup.check(1.1, 0.1, 0.1, True, np.array([0.0, 0.0, -3.5]))
    assert low.verdict == Verdict.ABORT and "floor" in low.reason
    assert sup.check(1.2, 0.1, 0.1, True, np.array([0.0, 0.0, -10.0])).verdict == Verdict.OK
    late = sup.check(61.0, 0.1, 0.1, True, np.array([0.0, 0.0, -10.0]))
    assert late.verdict == Verdict.ABORT and "not settled" in late.reason
    assert sup.events["approach"] == 2
    sup.enter(Phase.LANDING, 62.0)  # the floor is the approach's: the landing goes lower
    assert sup.check(63.0, 0.1, 0.1, True, np.array([0.0, 0.0, -1.0])).verdict == Verdict.OK


@pytest.mark.parametrize("push_d_m_s2", [0.4, -0.4])
def test_approach_hold_keeps_its_height_against_a_steady_push(push_d_m_s2):
    """The approach law holds the point over the pad with a steady push (wind) on the
    vehicle; PID_rel with its descent set to zero (the old approach law) drifts away."""
    from companion.guidance import HoverHold, Kinematics
    from sitl.vehicle import VehicleBatch

    def fly(law) -> float:
        v = VehicleBatch(1, 4, 0.1)
        v.set_state(np.array([0]), np.array([[0.0, 0.0, -10.0]]), np.zeros((1, 3)), np.zeros((1, 3)))
        zero = np.zeros((1, 3))
        target = np.array([[0.0, 0.0, -10.0]])
        for _ in range(600):
            k = Kinematics(v.pos_ned_m, v.vel_ned_m_s, v.accel_ned_m_s2, target, zero, zero)
            v.step(law.accel(k, 0.1) + np.array([[0.1, -0.1, push_d_m_s2]]))
        return float(np.abs(v.pos_ned_m - target).max())

    assert fly(HoverHold(1)) < 0.3
    assert fly(PidRel(1, descent_max_m_s=0.0)) > 5.0


def land_on_a_rising_deck(beacon_error_m_s, reported_after_contact_m_s=0.0, descent_m_s=0.15, gear_samples=1):
    """The deck rises at 0.3 m/s, the vehicle comes down at ``descent_m_s`` (0.15: 0.45 m/s
    relative, soft). The beacon's velocity is off by ``beacon_error_m_s`` (its position is
    right). At contact the vehicle is carried up with the deck; its reported velocity
    then is the deck's plus ``reported_after_contact_m_s``, reached over ``gear_samples``
    samples (a landing gear that gives)."""
    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()
    world.run(3.0)
    assert comp.supervisor.phase == Phase.LANDING
    deck_d, dt = -0.3, 0.05
    world.pad[1] = np.array([0.0, 0.0, deck_d + beacon_error_m_s])  # what the beacon says
    on_deck_samples = 0
    for _ in range(round((Companion.CONFIRM_S + 7.0) / dt)):  # the descent, then the wait for a word
        world.pad[0] = world.pad[0] + np.array([0.0, 0.0, deck_d * dt])
        on_deck = world.veh[0][2] >= world.pad[0][2]
        on_deck_samples += on_deck
        settled = deck_d + reported_after_contact_m_s
        share = min(on_deck_samples / gear_samples, 1.0)
        world.veh[1] = np.array([0.0, 0.0, descent_m_s + share * (settled - descent_m_s) if on_deck else descent_m_s])
        world.veh[0] = world.pad[0].copy() if on_deck else world.veh[0] + world.veh[1] * dt
        world.step(dt)
        if comp.outcome:
            break
    return comp.summary()


def test_impact_is_the_vehicles_own_velocity_jump_not_the_beacons_velocity():
    """The beacon overstates the deck's rise by 0.25 m/s: from the relative state the
    touchdown looks like 0.7 m/s, a crash. The vehicle's own velocity drops by 0.45 m/s at
    contact and then moves as the deck does: a soft landing, which it was."""
    s = land_on_a_rising_deck(beacon_error_m_s=-0.25)
    assert s["outcome"] == "landed" and s["v_rel_z"] == pytest.approx(0.45, abs=0.03)
    assert s["at_touchdown"]["impact_from"] == "velocity jump" and s["v_dz"] == pytest.approx(0.15, abs=0.03)


def test_a_contact_spread_over_two_samples_is_judged_whole():
    """0.9 m/s relative, the velocity change spread over two samples by the gear: half of
    it would read as a soft 0.45."""
    s = land_on_a_rising_deck(beacon_error_m_s=0.0, descent_m_s=0.6, gear_samples=2)
    assert s["at_touchdown"]["impact_from"] == "velocity jump"
    assert s["outcome"] == "crashed" and s["v_rel_z"] == pytest.approx(0.9, abs=0.03)


def test_impact_falls_back_to_the_relative_state_when_the_vehicle_does_not_move_with_the_deck():
    s = land_on_a_rising_deck(beacon_error_m_s=-0.25, reported_after_contact_m_s=0.6)
    assert s["at_touchdown"]["impact_from"] == "relative state"
    assert s["outcome"] == "crashed" and s["v_rel_z"] == pytest.approx(0.7, abs=0.05)


def test_crash_disarm_after_the_vehicle_settled_on_the_deck_keeps_the_impact():
    """A hard contact the autopilot reports first (crash disarm), after one sample that
    already shows the vehicle glued to the deck just above the pad estimate: the
    touchdown's impact is the descent's, not the glued sample's zero."""
    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()
    world.run(3.0)
    assert comp.supervisor.phase == Phase.LANDING
    world.veh[1] = np.array([0.0, 0.0, 1.2])
    while -world.veh[0][2] > 0.08:  # hit the deck at 1.2 m/s
        world.veh[0] = world.veh[0] + world.veh[1] * 0.05
        world.step()
    world.veh[0], world.veh[1] = np.array([0.0, 0.0, -0.01]), np.zeros(3)  # glued, 1 cm up
    world.step()
    world.armed = False
    for _ in range(10):
        world.step()
        if comp.outcome:
            break
    s = comp.summary()
    assert s["outcome"] == "crashed" and s["v_rel_z"] == pytest.approx(1.2, abs=0.05)


@pytest.mark.parametrize("seen_by", ["landed state", "height", "dwell"])
def test_a_soft_contact_seen_late_keeps_the_impact_of_its_approach(seen_by):
    """The vehicle touches a still deck at 0.12 m/s and is carried by it, but the beacon's
    pad reads 5 mm low: the estimates keep it 5 mm up. The contact is seen 0.3 s later, by
    the autopilot's landed state or when the pad reads right, or, with neither, after
    DWELL_S that near the pad. Too soft for a velocity jump (under the flight's braking),
    the impact is the approach's relative speed, not the glued samples' zero (the SITL's
    soft touchdowns on the USV record read 0.00 so, against a truth of 0.09 m/s:
    docs/reliability.md, "The companion's impact estimate")."""
    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()
    world.run(3.0)
    assert comp.supervisor.phase == Phase.LANDING
    world.pad[0] = np.array([0.0, 0.0, 0.005])  # the beacon's pad, 5 mm below the deck
    world.veh[1] = np.array([0.0, 0.0, 0.12])
    while world.veh[0][2] + world.veh[1][2] * 0.05 < 0.0:
        world.veh[0] = world.veh[0] + world.veh[1] * 0.05
        world.step()
    world.veh[0], world.veh[1] = np.zeros(3), np.zeros(3)  # on the deck, carried by it
    on_deck_s = world.t
    world.run(0.3)
    assert comp.touchdown is None  # not seen yet
    if seen_by == "landed state":
        world.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
    elif seen_by == "height":
        world.pad[0] = np.zeros(3)
    while comp.touchdown is None and world.t < on_deck_s + 2.0:
        world.step()
    assert world.t - on_deck_s <= Companion.DWELL_S + 0.2
    if seen_by == "dwell":  # nothing else says so
        assert world.t - on_deck_s >= Companion.DWELL_S
    world.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND  # the autopilot's word, for the end
    for _ in range(round((Companion.CONFIRM_S + 2.0) / 0.05)):
        world.step()
        if comp.outcome:
            break
    s = comp.summary()
    assert s["at_touchdown"]["impact_from"] == "relative state"
    assert s["outcome"] == "landed" and s["v_rel_z"] == pytest.approx(0.12, abs=0.02)


def takeoff_world():
    """A Copter disarmed in LOITER on the pad, the companion told to take off."""
    comp, out = make(takeoff=True, approach_height_m=5.0)
    world = World(comp, veh_pos=(0.0, 0.0, 0.0))
    world.mode, world.armed = COPTER_MODES["LOITER"], False
    world.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
    world.start()
    world.run(3.0)
    assert comp.supervisor.phase == Phase.TAKEOFF
    return comp, out, world


def sent(out, cmd):
    return [p for c, p in out.commands if c == cmd]


def test_takeoff_asks_for_guided_and_arm_at_a_retry_rate_and_then_leaves_the_pilot_alone():
    """Until the vehicle is GUIDED and armed the companion asks for both once a
    TAKEOFF_RETRY_S (not every tick); after it has been, a pilot who disarms it on the deck
    (or takes the mode) has it: the companion stops, and asks for nothing again."""
    comp, out, world = takeoff_world()
    world.run(2.0)
    arms = [p for p in sent(out, mavlink.MAV_CMD_COMPONENT_ARM_DISARM) if p[0] == 1]
    assert 2 <= len(arms) <= 2.0 / Companion.TAKEOFF_RETRY_S + 2 and len(out.modes) == len(arms)
    world.mode, world.armed = GUIDED, True
    world.run(1.5)  # a heartbeat a second
    assert sent(out, mavlink.MAV_CMD_NAV_TAKEOFF) and comp.outcome is None
    world.armed = False  # the pilot disarms before it has climbed
    n = len(out.commands), len(out.modes)
    world.run(2.0)
    assert comp.outcome == "aborted" and "during the takeoff" in comp.reason
    assert (len(out.commands), len(out.modes)) == n  # no re-arm, no mode taken back


def test_a_takeoff_that_is_not_taken_is_asked_again_then_given_up_on_the_deck():
    """NAV_TAKEOFF lost or refused: asked again each TAKEOFF_RETRY_S while the vehicle sits
    on the deck; after TAKEOFF_MAX_S the companion stops and asks for the disarm (no climb-out
    from a deck it never left), rather than leave it armed and idling there."""
    comp, out, world = takeoff_world()
    world.mode, world.armed = GUIDED, True
    world.run(3.5)
    assert len(sent(out, mavlink.MAV_CMD_NAV_TAKEOFF)) >= 3 and comp.outcome is None
    world.run(Companion.TAKEOFF_MAX_S)
    assert comp.outcome == "aborted" and "takeoff not taken" in comp.reason
    assert sent(out, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)[-1][0] == 0 and not out.velocities


def test_a_takeoff_given_up_in_the_air_climbs_clear_rather_than_disarm():
    """Not at height after TAKEOFF_MAX_S but airborne by the autopilot's word (hovering 1 m
    over the deck): no disarm (refused in flight, and nobody commanding then), an abort."""
    comp, out, world = takeoff_world()
    world.mode, world.armed = GUIDED, True
    world.landed_state = mavlink.MAV_LANDED_STATE_IN_AIR
    world.veh[0] = np.array([0.0, 0.0, -0.2])  # under the 0.3 m that counts as taken
    while comp.supervisor.phase == Phase.TAKEOFF and world.t < Companion.TAKEOFF_MAX_S + 5.0:
        world.step()
    assert comp.supervisor.phase == Phase.CLIMB_OUT and comp.outcome is None  # 0.2 m over a deck: climb clear
    assert out.velocities and out.velocities[-1][1][2] < 0  # up
    assert not [p for p in sent(out, mavlink.MAV_CMD_COMPONENT_ARM_DISARM) if p[0] == 0]


def test_a_takeoff_taken_goes_on_to_the_approach():
    comp, out, world = takeoff_world()
    world.mode, world.armed = GUIDED, True
    world.landed_state = mavlink.MAV_LANDED_STATE_IN_AIR
    for _ in range(200):
        world.veh[0] = world.veh[0] + np.array([0.0, 0.0, -0.1])  # climbing at 2 m/s
        world.step()
        if comp.supervisor.phase != Phase.TAKEOFF:
            break
    assert comp.supervisor.phase == Phase.APPROACH and comp.outcome is None
    assert len(sent(out, mavlink.MAV_CMD_NAV_TAKEOFF)) == 1  # taken: not asked again


@pytest.mark.parametrize(
    "vehicle_type", [mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_TYPE_VTOL_QUADROTOR, mavlink.MAV_TYPE_GROUND_ROVER]
)
def test_an_ardupilot_vehicle_that_is_not_a_copter_is_refused(vehicle_type):
    """ArduPlane (a quadplane too) and Rover number their modes otherwise (4 is ACRO on
    Plane): refused at its first HEARTBEAT, nothing sent to it."""
    comp, out = make(engage=True)
    beat = heartbeat(COPTER_MODES["LOITER"], True)
    beat.type = vehicle_type
    comp.on_message(beat, 0.0)
    assert comp.outcome == "aborted" and f"MAV_TYPE {vehicle_type}" in comp.reason and "multicopter" in comp.reason
    world = World(comp)
    world.mode = COPTER_MODES["LOITER"]
    world.run(2.0)
    assert not out.modes and not out.commands and not out.setpoints


def test_home_position_is_not_the_origin():
    """LOCAL_POSITION_NED is relative to the EKF origin (GPS_GLOBAL_ORIGIN); ArduPilot moves
    home to wherever it arms, on a ship maybe kilometres away."""
    comp, _ = make()
    comp.on_message(heartbeat(), 0.0)
    comp.on_message(origin_msg("HOME_POSITION", north_deg=0.001), 0.1)
    assert comp.ship.origin is None and "origin" not in comp.seen
    comp.on_message(origin_msg("GPS_GLOBAL_ORIGIN"), 0.2)
    assert comp.ship.origin is not None and "origin" in comp.seen


def down_on_the_pad():
    """A landing 1 m over a still pad, then the vehicle on it: the touchdown under way."""
    comp, out = make(approach_height_m=1.0)
    world = World(comp, veh_pos=(0.0, 0.0, -1.0))
    world.start()
    world.run(3.0)
    world.veh[0], world.veh[1] = np.zeros(3), np.zeros(3)
    world.run(0.2)
    assert comp.supervisor.phase == Phase.TOUCHDOWN
    return comp, out, world


def test_a_touchdown_confirmed_by_the_landed_state_is_disarmed():
    """The disarms sent before the land detector fired were refused; once the autopilot says
    landed, one more is sent (a Copter left armed in GUIDED idles on the deck)."""
    comp, out, world = down_on_the_pad()
    world.run(Companion.SETTLE_S + 0.2)
    assert comp.supervisor.phase == Phase.TOUCHDOWN and comp.outcome is None
    before = len(sent(out, mavlink.MAV_CMD_COMPONENT_ARM_DISARM))
    world.feed(Msg("EXTENDED_SYS_STATE", vtol_state=3, landed_state=mavlink.MAV_LANDED_STATE_ON_GROUND))
    comp.tick(world.t)  # the same instant as the last tick: no press retry is due
    assert comp.outcome == "landed" and comp.summary()["touchdown_confirmed_by"] == "landed state"
    disarms = sent(out, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert len(disarms) == before + 1 and disarms[-1][0] == 0
    world.run(1.2)  # lost, or not yet taken: asked again
    assert len(sent(out, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)) >= before + 3 and comp.handing_back
    world.armed = False
    world.run(1.1)
    assert not comp.handing_back and comp.summary()["handback"]["mode_after"] == "DISARMED"


def test_another_component_of_the_vehicles_system_is_not_the_autopilot():
    """A gimbal on the vehicle's system (MAV_COMP_ID_GIMBAL) stamps its messages on a boot clock
    of its own: counted foreign and ignored, never read as the autopilot rebooting, and the
    autopilot's own state goes on being taken."""
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(3.0)
    rejected, seen = comp.counts["rejected"], comp.seen["LOCAL_POSITION_NED"]
    gimbal = mavlink.MAV_COMP_ID_GIMBAL
    for i in range(30):
        world.feed(Msg("ATTITUDE", compid=gimbal, time_boot_ms=500_000 + 100 * i, roll=0.5, pitch=0.0, yaw=1.0))
        world.feed(other_heartbeat(mavlink.MAV_TYPE_GIMBAL, mavlink.MAV_AUTOPILOT_INVALID, compid=gimbal))
    world.run(1.0)
    assert comp.counts["foreign"] >= 60 and comp.counts["rejected"] == rejected
    assert comp.seen["LOCAL_POSITION_NED"] > seen and comp.outcome is None


def aborted_far_from_the_deck():
    """A descent whose beacon goes silent until the companion aborts and hands back."""
    comp, out, world = descending()
    world.ship_alive = False
    world.run(Limits().ship_abort_after_s + 1.5)
    assert comp.outcome == "aborted" and comp.handing_back and out.modes[-1] == COPTER_MODES["LOITER"]
    return comp, out, world


def test_a_hand_back_is_asked_again_until_the_autopilot_shows_it():
    """A hand-back's DO_SET_MODE may be lost (or refused): asked again every HANDBACK_RETRY_S
    until the HEARTBEAT shows the mode; then the companion is done with it."""
    comp, out, world = aborted_far_from_the_deck()
    world.run(1.2)  # the vehicle still says GUIDED: asked again
    assert len(out.modes) >= 2 and set(out.modes) == {COPTER_MODES["LOITER"]} and comp.handing_back
    world.mode = COPTER_MODES["LOITER"]
    world.run(1.1)  # a heartbeat a second
    n = len(out.modes)
    world.run(2.0)
    assert not comp.handing_back and len(out.modes) == n
    assert comp.summary()["handback"] == {"mode": "LOITER", "requests": n, "confirmed": True, "mode_after": "LOITER"}


def test_a_hand_back_the_pilot_overrides_is_not_asked_for_again():
    """The pilot (or a failsafe) puts the vehicle in another mode than the hand-back's: it is
    out of GUIDED, theirs, and the companion stops asking for LOITER."""
    comp, out, world = aborted_far_from_the_deck()
    world.mode = COPTER_MODES["STABILIZE"]
    world.feed(heartbeat(world.mode, world.armed))
    world.run(0.2)
    n = len(out.modes)
    world.run(2.0)
    assert len(out.modes) == n and not comp.handing_back
    assert comp.summary()["handback"]["mode_after"] == "STABILIZE"


def test_the_interrupted_run_hands_back_when_it_was_commanding():
    """The process's own time limit mid-descent: handed back as an abort would be."""
    comp, out, world = descending()
    comp.time_out("no result after 240 s")
    assert comp.outcome == "aborted" and comp.handing_back and out.modes[-1] == COPTER_MODES["LOITER"]


def test_a_hand_back_never_shown_is_given_up_with_a_warning():
    comp, out, world = aborted_far_from_the_deck()
    world.run(Companion.HANDBACK_CONFIRM_S + 1.0)
    hb = comp.summary()["handback"]
    assert hb["confirmed"] is False and not comp.handing_back
    assert hb["requests"] == pytest.approx(Companion.HANDBACK_CONFIRM_S / Companion.HANDBACK_RETRY_S, abs=1)
    assert any("LOITER not taken" in t for t in out.texts)
    n = len(out.modes)
    world.run(2.0)
    assert len(out.modes) == n  # given up: nothing more sent


def test_without_highres_imu_the_companion_asks_for_scaled_imu_and_flies_on_it():
    """ArduPilot builds HIGHRES_IMU only for boards of more than 1 MB flash: with none in
    IMU_FALLBACK_AFTER_S of the gates the companion asks for SCALED_IMU (milli-g) instead,
    passes the gates on it and measures the acceleration from it."""
    comp, out = make()
    world = World(comp)
    world.imu = "SCALED_IMU"
    world.veh[2] = np.array([0.3, -0.2, 0.5])
    world.start()
    world.run(2.0)
    assert comp.supervisor.phase == Phase.GATES and "HIGHRES_IMU" in comp.streams()
    assert any("HIGHRES_IMU" in g for g in comp.missing_gates(world.t))
    world.run(IMU_FALLBACK_AFTER_S)
    assert "SCALED_IMU" in comp.streams() and "HIGHRES_IMU" not in comp.streams()
    world.run(3.0)
    assert comp.supervisor.phase != Phase.GATES and comp.outcome is None
    assert np.allclose(comp.vehicle.acc, world.veh[2], atol=0.02)


def test_scaled_imu_is_not_flown_on_while_highres_imu_comes():
    """Both coming: HIGHRES_IMU (float m/s^2) is the one used, SCALED_IMU ignored."""
    comp, out = make()
    world = World(comp)
    world.start()
    world.run(IMU_FALLBACK_AFTER_S + 3.0)
    assert comp.imu == "HIGHRES_IMU" and comp.supervisor.phase != Phase.GATES
    acc = comp.vehicle.acc.copy()
    world.feed(Msg("SCALED_IMU", time_boot_ms=int(world.t * 1000), xacc=500, yacc=0, zacc=-1000))
    assert np.array_equal(comp.vehicle.acc, acc)


def test_a_refused_disarm_on_the_deck_falls_back_to_land_and_the_pilot_is_not_disarmed():
    """The disarm after a landed-state touchdown refused for HANDBACK_CONFIRM_S: handed to
    LAND (it disarms on its own detector). And a DISARMED hand-back ends, with no more
    disarms, once the pilot has the vehicle in another mode."""
    for pilot in (False, True):
        comp, out, world = down_on_the_pad()
        world.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
        world.run(1.0)
        assert comp.outcome == "landed" and comp.handback["mode"] == "DISARMED"
        requests = comp.summary()["disarm"]["requests"]
        if pilot:
            world.mode = COPTER_MODES["LOITER"]
            world.run(1.1)
            n = len(out.commands)
            world.run(2.0)
            assert not comp.handing_back and len(out.commands) == n and not out.modes
            assert comp.handback["mode_after"] == "LOITER"
        else:
            world.run(Companion.HANDBACK_CONFIRM_S + 0.2)
            assert comp.handback["mode"] == "LAND" and out.modes[-1] == COPTER_MODES["LAND"]
        assert comp.summary()["disarm"]["requests"] == requests  # the touchdown's count, not the hand-back's


def test_the_time_limit_by_phase():
    """The process's time limit: in the gates, nothing sent; near the deck, a climb-out
    first (as an abort there); on the deck mid-touchdown, LAND."""
    comp, out = make()
    World(comp).start()
    comp.time_out("no result")
    assert comp.outcome == "aborted" and not out.modes and comp.handback is None
    comp, out, world = descending()
    world.veh[0] = np.array([0.0, 0.0, -1.0])  # 1 m over the pad
    world.run(0.3)
    comp.time_out("no result")
    assert comp.supervisor.phase == Phase.CLIMB_OUT and comp.outcome is None
    comp, out, world = down_on_the_pad()
    comp.time_out("no result")
    assert comp.outcome == "aborted" and comp.handback["mode"] == "LAND" and out.modes[-1] == COPTER_MODES["LAND"]


@dataclass
class LawWithDescent(PidRel):
    """pid-rel with a descent law beside it, as a policy file's ``PpoGuidance`` has one."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.descent = CalmDescent(1)

    def reset(self, index) -> None:
        super().reset(index)
        self.descent.reset(index)


def test_a_hold_mid_descent_hands_the_descent_law_over_for_good():
    """A policy file's descent law flies fast over a calm deck: after a hold on stale data
    the landing resumes with the network, never with that fast descent."""
    law = LawWithDescent(1)
    comp, out = make(law)
    world = World(comp)
    world.start()
    world.run(3.0)
    assert comp.supervisor.phase == Phase.LANDING and not law.descent.handed_over[0]
    world.ship_alive = False
    world.run(1.0)  # past the 0.6 s beacon limit: a hold
    assert any("Hold" in t for t in out.texts) and law.descent.handed_over[0]
    s = comp.summary()
    assert s["descent_law_s"] == 0.0  # it never flew here (its tracker is the policy's, not fed)
    assert make()[0].summary()["descent_law_s"] is None  # a law without one
    assert s["dock_s"] is None and make()[0].summary()["dock_s"] is None  # no dock in either
    assert s["follow_s"] is None


@dataclass
class LawWithDock(PidRel):
    """pid-rel with a chain of descent laws beside it (a calm descent, a dock)."""

    chain: str = "calm-fast-v1+wave-dock-v2"

    def __post_init__(self) -> None:
        super().__post_init__()
        self.descent = make_descent(self.chain, 1)

    def reset(self, index) -> None:
        super().reset(index)
        self.descent.reset(index)


def test_the_deck_dock_flies_only_over_a_fast_loop_told_its_delay():
    """Over a loop whose TIMESYNC round trip is unknown or over ``dock_max_round_trip_s``
    the companion hands the dock over for good; over a faster one it is left to judge the
    deck, told the round trip as the loop's delay to plan through. The calm descent is not
    touched."""
    for echo_s, docks in ((None, False), (0.4, False), (0.12, True), (0.01, True)):
        law, logs, out = LawWithDock(1), [], Outbox()
        comp = Companion(CompanionConfig(guidance="pid-rel", approach_settle_s=0.5), law, out, log=logs.append)
        world = World(comp)
        world.start()
        if echo_s is not None:
            world.run(1.0)
            sent = out.timesyncs[-1]
            comp.on_message(Msg("TIMESYNC", tc1=123, ts1=sent), sent / 1e9 + echo_s)
        world.run(3.0)
        assert comp.supervisor.phase == Phase.LANDING
        dock, calm = law.descent.laws[1], law.descent.laws[0]
        assert dock.handed_over[0] == (not docks)
        if docks:
            assert dock.loop_delay_s[0] == pytest.approx(echo_s, abs=0.006)
        assert not calm.handed_over[0] or calm.flown_steps[0] > 0  # its own handovers only
        assert comp.dock is dock and any("deck dock off" in t for t in logs) == (not docks)
        assert comp.summary()["dock_s"] == 0.0  # it never flew: pid-rel's deck is not fed to its tracker
        assert comp.summary()["follow_s"] == 0.0


def test_a_dock_that_asks_is_given_the_deck_seen_before_the_descent():
    """``wave-dock-v3`` asks for 20 s of the deck seen before the descent (``watch_s``):
    the approach hover waits until the beacon's track holds that much (``dock_watch_s``;
    0: no wait), and at the landing's start the companion gives it the track, at the
    dock's 0.1 s, the newest the pad then. ``wave-dock-v2`` asks for none: no wait, none given."""
    cases = (
        ("calm-fast-v1+wave-dock-v3", 20.0),
        ("calm-fast-v1+wave-dock-v3", 0.0),
        ("calm-fast-v1+wave-dock-v2", 20.0),
    )
    for chain, wait_s in cases:
        wants = chain.endswith("v3")
        law, logs, out = LawWithDock(1, chain=chain), [], Outbox()
        cfg = CompanionConfig(guidance="pid-rel", approach_settle_s=0.5, dock_watch_s=wait_s)
        comp = Companion(cfg, law, out, log=logs.append)
        world = World(comp)
        world.start()
        heave = lambda t: 0.5 * np.sin(0.8 * t)  # noqa: E731  (up, m)
        while comp.supervisor.phase != Phase.LANDING and world.t < 30.0:
            world.pad = [np.array([0.0, 0.0, -heave(world.t)]), np.array([0.0, 0.0, -0.4 * np.cos(0.8 * world.t)])]
            world.step()
        assert comp.supervisor.phase == Phase.LANDING
        dock = law.descent.laws[1]
        waited = comp.guidance_start_s >= 20.0
        assert waited == (wants and wait_s > 0)
        if not wants:
            assert dock.deck.count[0] == 0 and not any("seen before the descent" in t for t in logs)
            continue
        given = int(dock.deck.count[0])
        assert given >= (200 if waited else 10) and any("seen before the descent" in t for t in logs)
        start = comp.guidance_start_s
        want = heave(start - 0.1 * np.arange(given))  # newest first, as the memory holds it
        np.testing.assert_allclose(dock.deck.buf[:given, 0], want, atol=0.03)


def test_the_approach_holds_its_height_over_the_decks_level_not_riding_the_heave():
    """A deck heaving +-0.8 m at 1.9 rad/s (1.5 m/s, 2.9 m/s^2 at its peaks, the fast decks
    the fault matrix's hard cell crashed on) and a vehicle (the SITL's inner-loop model)
    flying the companion's setpoints 0.1 s late, as over a 50 ms link each way. The hover
    holds 10 m over the deck's mean level: its height moves far less than the deck, it
    settles, and the descent begins near still (training starts within 0.5 m/s). Riding
    the heave (the hover before), it swung 3-4 m and began descents climbing at 1.8 m/s."""
    from sitl.vehicle import VehicleBatch

    out = Outbox()
    comp = Companion(CompanionConfig(guidance="pid-rel", approach_settle_s=20.0), PidRel(1), out)
    world = World(comp)
    vehicle = VehicleBatch(1, 4, 0.05)
    vehicle.set_state(np.array([0]), np.array([[0.0, 0.0, -10.0]]), np.zeros((1, 3)), np.zeros((1, 3)))
    lag = 2  # steps of 0.05 s: the setpoints act 0.1 s late
    world.start()
    heights, acting = [], deque([np.zeros(3)] * lag)
    while comp.supervisor.phase != Phase.LANDING and world.t < 40.0:
        t = world.t
        world.pad = [np.array([0.0, 0.0, -0.8 * np.sin(1.9 * t)]), np.array([0.0, 0.0, -1.52 * np.cos(1.9 * t)])]
        world.veh = [vehicle.pos_ned_m[0].copy(), vehicle.vel_ned_m_s[0].copy(), vehicle.accel_ned_m_s2[0].copy()]
        sent = len(out.setpoints)
        world.step()
        acting.append(out.setpoints[-1][1] if len(out.setpoints) > sent else acting[-1])
        vehicle.step(acting.popleft()[None, :])
        if t > 8.0:
            heights.append(-vehicle.pos_ned_m[0, 2])
    assert comp.supervisor.phase == Phase.LANDING, "the approach never settled"
    assert np.ptp(heights) < 0.6, f"the hover rode the heave: {np.ptp(heights):.2f} m peak to peak"
    assert abs(vehicle.vel_ned_m_s[0, 2]) < 0.3
    assert abs(np.mean(heights) - 10.0) < 0.5
