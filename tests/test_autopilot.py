"""The emulated autopilot without sockets: modes, arming, targets, contact, wind, noise."""

import numpy as np
import pytest

from companion.link import VELOCITY_ONLY_MASK
from sitl.autopilot import ACCEL_ONLY_MASK, MODES, Autopilot, Params
from sitl.vsqp_sitl import SitlConfig, SitlConfigError, make_sitl_ship
from tests.sitl_harness import mavlink

OK = mavlink.MAV_RESULT_ACCEPTED


def autopilot(start="airborne", ship="paper", **kw):
    return Autopilot(make_sitl_ship(ship, 600, 0), physics_dt_s=0.01, start=start, **kw)


def test_accel_only_mask_is_0x0c3f():
    assert ACCEL_ONLY_MASK == 0x0C3F


def test_land_mode_descends_at_land_speed_and_disarms_on_the_deck():
    ap = autopilot()
    assert ap.land() == OK
    ap.step(8.0)
    assert ap.vel_ned_m_s[2] == pytest.approx(0.5, abs=0.05)
    ap.step(40.0)
    assert ap.on_deck and not ap.armed and ap.touchdown is not None
    assert any("Touchdown" in t or "Crash" in t for _, t in ap.events)


def test_the_land_detector_refuses_a_disarm_for_its_first_second_on_the_deck():
    """As ArduCopter's and PX4's: on the deck, the landed state stays in-air and a disarm is
    refused until SIM_LAND_DET has passed; then on-ground, and the disarm is accepted."""
    ap = autopilot(ship="seastate:2")
    pad = ap.pad
    near = pad.pos_ned_m[:1] + [0.0, 0.0, -0.02]  # 2 cm over the pad, closing at 0.2 m/s
    ap.vehicle.set_state(np.array([0]), near, pad.vel_ned_m_s[:1] + [0.0, 0.0, 0.2], pad.acc_ned_m_s2[:1])
    ap.clear_of_deck = True
    while ap.touchdown is None:
        ap.step(0.01)
        assert ap.t_s < 1.0
    assert ap.on_deck and not ap.touchdown.crashed and ap.armed
    contact_s = ap.touchdown.time_s
    assert ap.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
    assert ap.arm(False) == mavlink.MAV_RESULT_FAILED and ap.armed
    while ap.t_s < contact_s + ap.params["SIM_LAND_DET"] - 0.05:
        ap.step(0.01)
    assert ap.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR and ap.arm(False) == mavlink.MAV_RESULT_FAILED
    ap.step(0.1)
    assert ap.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    assert ap.arm(False) == OK and not ap.armed


def test_a_vehicle_pressed_back_onto_the_deck_after_a_lift_off_touches_down_again():
    """Lifted off by an upward acceleration target and then flown back down (the companion
    presses onto the deck until the autopilot confirms): inside the clearance it is not
    carried as a climbing vehicle is, it touches down, and the land detector can fire."""
    ap = autopilot(ship="seastate:2")
    pad = ap.pad
    near, closing = pad.pos_ned_m[:1] + [0.0, 0.0, -0.02], pad.vel_ned_m_s[:1] + [0.0, 0.0, 0.2]
    ap.vehicle.set_state(np.array([0]), near, closing, pad.acc_ned_m_s2[:1])
    while ap.touchdown is None:
        ap.step(0.01)
    up = ACCEL_ONLY_MASK
    assert ap.set_position_target(up, mavlink.MAV_FRAME_LOCAL_NED, (0, 0, 0), (0, 0, 0), (0, 0, -1.0))
    assert not ap.on_deck  # lifted off
    ap.step(0.05)
    for _ in range(100):  # the deck falls away at first: about 2.5 s back down to it
        vz = float(ap.pad.vel_ned_m_s[0, 2]) + 0.3
        ap.set_position_target(VELOCITY_ONLY_MASK, mavlink.MAV_FRAME_LOCAL_NED, (0, 0, 0), (0, 0, vz), (0, 0, 0))
        ap.step(0.05)
        if ap.on_deck:
            break
    assert ap.on_deck and len(ap.touchdowns) == 2
    ap.step(ap.params["SIM_LAND_DET"])
    assert ap.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    # a velocity target faster up than the deck lifts off it (a hold's climb, an abort's)
    pad_vz = float(ap.pad.vel_ned_m_s[0, 2])
    ap.set_position_target(VELOCITY_ONLY_MASK, mavlink.MAV_FRAME_LOCAL_NED, (0, 0, 0), (0, 0, pad_vz - 1.0), (0, 0, 0))
    assert not ap.on_deck


def test_px4_engages_offboard_only_on_a_live_stream_and_holds_when_it_stops():
    """PX4's rules: airborne it waits in LOITER; OFFBOARD is refused without setpoints
    arriving, engaged with them (flying the one streamed before the switch), and left for
    LOITER, its offboard-loss failsafe, COM_OF_LOSS_T after the last."""
    ap = autopilot(dialect="px4")
    assert ap.mode == "LOITER" and "GUID_TIMEOUT" not in ap.params.values
    assert ap.set_mode(MODES["GUIDED"]) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED and ap.mode == "LOITER"
    frame, up = mavlink.MAV_FRAME_LOCAL_NED, (0.0, 0.0, -1.0)
    assert not ap.set_position_target(ACCEL_ONLY_MASK, frame, (0, 0, 0), (0, 0, 0), up)  # noted, not flown
    ap.step(0.1)
    assert abs(ap.vel_ned_m_s[2]) < 0.05  # LOITER holds
    assert ap.set_mode(MODES["GUIDED"]) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # a stream of 0.1 s
    for _ in range(10):  # a second of it
        ap.set_position_target(ACCEL_ONLY_MASK, frame, (0, 0, 0), (0, 0, 0), up)
        ap.step(0.1)
    assert ap.set_mode(MODES["GUIDED"]) == OK and ap.mode == "GUIDED"
    for _ in range(10):
        assert ap.set_position_target(ACCEL_ONLY_MASK, frame, (0, 0, 0), (0, 0, 0), up)
        ap.step(0.1)
    assert ap.vel_ned_m_s[2] < -0.5  # the streamed climb is flown
    ap.step(ap.params["COM_OF_LOSS_T"] + 0.2)
    assert ap.mode == "LOITER" and any("offboard" in t for _, t in ap.events)


def test_hard_impact_is_a_crash():
    ap = autopilot(ship="seastate:2")
    ap.set_position_target(ACCEL_ONLY_MASK, mavlink.MAV_FRAME_LOCAL_NED, (0, 0, 0), (0, 0, 0), (0, 0, 2.5))
    for _ in range(60):
        ap.set_position_target(ACCEL_ONLY_MASK, mavlink.MAV_FRAME_LOCAL_NED, (0, 0, 0), (0, 0, 0), (0, 0, 2.5))
        ap.step(0.1)
        if ap.touchdown:
            break
    assert ap.touchdown.crashed and ap.touchdown.impact_m_s > 0.5 and not ap.armed


def test_targets_rejected_when_absurd_or_wrong_frame():
    ap = autopilot()
    frame = mavlink.MAV_FRAME_LOCAL_NED
    assert ap.set_position_target(ACCEL_ONLY_MASK, frame, (0, 0, 0), (0, 0, 0), (1.0, 0, 0))
    assert not ap.set_position_target(ACCEL_ONLY_MASK, frame, (0, 0, 0), (0, 0, 0), (float("nan"), 0, 0))
    assert not ap.set_position_target(ACCEL_ONLY_MASK, frame, (0, 0, 0), (0, 0, 0), (1e6, 0, 0))
    assert not ap.set_position_target(ACCEL_ONLY_MASK, mavlink.MAV_FRAME_BODY_NED, (0, 0, 0), (0, 0, 0), (1, 0, 0))


def test_velocity_and_position_targets_are_tracked():
    ap = autopilot()
    vel_only = 0x0FFF & ~(
        mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
        | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
        | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    )
    for _ in range(50):
        ap.set_position_target(vel_only, mavlink.MAV_FRAME_LOCAL_NED, (0, 0, 0), (1.0, 0, 0), (0, 0, 0))
        ap.step(0.1)
    assert ap.vel_ned_m_s[0] == pytest.approx(1.0, abs=0.05)
    pos_only = 0x0FFF & ~(
        mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
        | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
        | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
    )
    for _ in range(200):
        ap.set_position_target(pos_only, mavlink.MAV_FRAME_LOCAL_NED, (3.0, -2.0, -8.0), (0, 0, 0), (0, 0, 0))
        ap.step(0.1)
    np.testing.assert_allclose(ap.pos_ned_m, [3.0, -2.0, -8.0], atol=0.05)


def test_wind_gusts_disturb_and_noise_is_only_in_reports():
    calm, windy = autopilot(), autopilot(params=Params())
    windy.params.set("SIM_WIND_SPD", 1.0)
    calm.set_mode(MODES["LOITER"])
    windy.set_mode(MODES["LOITER"])
    calm.step(20.0)
    windy.step(20.0)
    assert np.linalg.norm(calm.vel_ned_m_s) < 0.01
    assert np.linalg.norm(windy.vel_ned_m_s - calm.vel_ned_m_s) > 0.01


def test_params_refuse_bad_values_and_read_only():
    p = Params()
    assert not p.set("GUID_TIMEOUT", float("nan")) and not p.set("GUID_TIMEOUT", 1e6)
    assert not p.set("SIM_SPEEDUP", 5.0) and not p.set("NOPE", 1.0)
    assert p.set("LAND_SPEED", 30.0) and p["LAND_SPEED"] == 30.0


def test_sitl_config_checks():
    with pytest.raises(SitlConfigError, match="stream_rates_hz"):
        SitlConfig(stream_rates_hz={"FOO": 1.0})
    with pytest.raises(SitlConfigError, match="multiple of the 10 Hz"):
        SitlConfig(physics_hz=95)
    assert SitlConfig(stream_rates_hz={"ATTITUDE": 4.0}).stream_rates_hz["ATTITUDE"] == 4.0
