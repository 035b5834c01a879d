"""Property-based tests (hypothesis): parsers raise only their own clear error, and the
companion takes any message values without an exception or a non-finite setpoint."""

import io
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.cli import load_config
from companion.policy import SHIPPED_POLICY, PolicyFileError, load_policy
from sitl.vsqp_sitl import SitlConfigError, load_sitl_config
from tests.test_companion import Msg, World, make, mavlink
from tools.fault_relay import FaultSpecError, parse_spec
from training.train import ConfigError, train_config

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3),
    max_leaves=6,
)


def mapping(keys):
    """Dicts over the real keys (and some others) with values of any type."""
    return st.dictionaries(st.sampled_from([*keys, "bogus", "x"]), values, max_size=6)


SLOW = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@SLOW
@given(mapping(["env", "ppo", "run"]), mapping(["ship", "reward", "observation", "episode_s", "dt_s"]))
def test_train_config_raises_only_config_error(top, env):
    if "env" in top:
        top["env"] = env
    try:
        train_config(top, "fuzz.yaml")
    except ConfigError as exc:
        assert "fuzz.yaml" in str(exc)


@SLOW
@given(mapping(["out", "ship", "model", "physics_hz", "speedup", "start", "wind", "seed", "model_gain"]))
def test_sitl_config_raises_only_its_error(tmp_path, data):
    path = tmp_path / "sitl.yaml"
    path.write_text(yaml.safe_dump(data))
    try:
        load_sitl_config(path)
    except SitlConfigError as exc:
        assert "sitl.yaml" in str(exc) or "--" in str(exc)


@SLOW
@given(mapping(["guidance", "rate_hz", "vehicle_sysid", "approach_height_m", "limits", "takeoff"]))
def test_companion_config_raises_only_value_error(tmp_path, data):
    path = tmp_path / "companion.yaml"
    path.write_text(yaml.safe_dump(data))
    try:
        load_config(path, {})
    except ValueError as exc:
        assert "companion.yaml" in str(exc)


@SLOW
@given(st.dictionaries(st.sampled_from(["down", "up", "down_ship", "side"]), mapping(["loss", "latency_s", "silent"])))
def test_fault_spec_raises_only_its_error(data):
    try:
        parse_spec(data)
    except FaultSpecError:
        pass


POLICY_BYTES = Path(SHIPPED_POLICY).read_bytes()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_corrupt_policy_files_raise_policy_file_error(tmp_path, data):
    buf = bytearray(POLICY_BYTES)
    how = data.draw(st.sampled_from(["truncate", "flip", "random"]))
    if how == "truncate":
        buf = buf[: data.draw(st.integers(0, len(buf) - 1))]
    elif how == "flip":
        for i in data.draw(st.lists(st.integers(0, len(buf) - 1), min_size=1, max_size=8)):
            buf[i] ^= 0xFF
    else:
        buf = bytearray(data.draw(st.binary(max_size=2000)))
    path = tmp_path / "p.npz"
    path.write_bytes(bytes(buf))
    try:
        policy = load_policy(path)
    except PolicyFileError as exc:
        assert "p.npz" in str(exc)
        return
    out = policy.act(np.zeros((1, policy.obs_mean.shape[0])))  # a flip that zip did not notice still loads clean
    assert out.shape == (1, 3)


def test_a_policy_file_with_a_broken_array_header_is_a_policy_file_error(tmp_path):
    """Found by the test above: a flipped byte in an array's header, which numpy parses as
    a Python literal, raised SyntaxError / tokenize.TokenError out of load_policy. The
    shipped file is compressed, so the header is broken in an uncompressed copy of it (a
    flip in the compressed bytes hits a header only by luck)."""
    path = tmp_path / "p.npz"
    with zipfile.ZipFile(SHIPPED_POLICY) as src, zipfile.ZipFile(path, "w") as dst:
        for name in src.namelist():  # each member rewritten with its CRC: only the header is wrong
            member = src.read(name)
            if name == "w0.npy":
                member = member.replace(b"{'descr':", b"{'descr';", 1)  # not a Python literal
            dst.writestr(name, member)
    with pytest.raises(PolicyFileError, match="p.npz"):
        load_policy(path)


def _bad_float():
    return st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([math.nan, math.inf, 1e38]))


MESSAGE = st.one_of(
    st.builds(
        lambda tb, f: Msg("LOCAL_POSITION_NED", time_boot_ms=tb, x=f[0], y=f[1], z=f[2], vx=f[3], vy=f[4], vz=f[5]),
        st.integers(0, 2**32 - 1),
        st.lists(_bad_float(), min_size=6, max_size=6),
    ),
    st.builds(
        lambda tb, f: Msg("ATTITUDE", time_boot_ms=tb, roll=f[0], pitch=f[1], yaw=f[2]),
        st.integers(0, 2**32 - 1),
        st.lists(_bad_float(), min_size=3, max_size=3),
    ),
    st.builds(
        lambda f: Msg("HIGHRES_IMU", time_usec=0, xacc=f[0], yacc=f[1], zacc=f[2]),
        st.lists(_bad_float(), min_size=3, max_size=3),
    ),
    st.builds(
        lambda tb, ll, v: Msg(
            "GLOBAL_POSITION_INT",
            sysid=17,
            time_boot_ms=tb,
            lat=ll[0],
            lon=ll[1],
            alt=ll[2],
            relative_alt=0,
            vx=v[0],
            vy=v[1],
            vz=v[2],
            hdg=0,
        ),
        st.integers(0, 2**32 - 1),
        st.lists(st.integers(-(2**31), 2**31 - 1), min_size=3, max_size=3),
        st.lists(st.integers(-(2**15), 2**15 - 1), min_size=3, max_size=3),
    ),
    st.builds(lambda v: Msg("PARAM_VALUE", param_id="SIM_SPEEDUP", param_value=v), _bad_float()),
    st.builds(
        lambda lat, lon, alt: Msg("GPS_GLOBAL_ORIGIN", latitude=lat, longitude=lon, altitude=alt),
        st.integers(-(2**31), 2**31 - 1),
        st.integers(-(2**31), 2**31 - 1),
        st.integers(-(2**31), 2**31 - 1),
    ),
    st.builds(
        lambda s, m, b, a: Msg("HEARTBEAT", sysid=s, type=2, autopilot=a, base_mode=b, custom_mode=m),
        st.sampled_from([1, 2, 17, 255]),
        st.integers(0, 2**32 - 1),
        st.integers(0, 255),
        st.sampled_from(
            [mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_AUTOPILOT_GENERIC, 255]
        ),
    ),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 60), MESSAGE), max_size=25))
def test_companion_takes_any_message_values(injections):
    comp, out = make()
    world = World(comp)
    world.start()
    at = dict(injections)
    for i in range(70):  # 3.5 s: gates, approach and into the descent, with bad messages mixed in
        if i in at:
            comp.on_message(at[i], world.t)
        world.step()
    assert all(np.all(np.isfinite(a)) for _, a in out.setpoints)
    assert comp.summary()["outcome"] in ("aborted", "landed", "crashed")


def test_policy_error_names_a_wrong_layout(tmp_path):
    with np.load(io.BytesIO(POLICY_BYTES)) as z:
        data = dict(z)
    data["layout"] = np.array("deck99-v7")
    np.savez(tmp_path / "wrong.npz", **data)
    with pytest.raises(PolicyFileError, match="wrong.npz.*deck99-v7|deck99-v7.*wrong.npz"):
        load_policy(tmp_path / "wrong.npz")
