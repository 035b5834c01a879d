import math
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import training
from companion.observation import accel_to_action, action_to_accel
from training.env import (
    EnvConfig,
    LandingCore,
    VSQPShipLandingEnv,
    env_config,
    make_vec_env,
)


def test_gymnasium_and_sb3_checkers_pass():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # SB3's checker warns about problems
        sb3_check(VSQPShipLandingEnv(), warn=True)
    gym_check(VSQPShipLandingEnv(), skip_render_check=True)


def test_registered_id():
    env = gym.make(training.ENV_ID, ship="paper", observation="deck12-v1")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (12,)
    assert env.action_space.shape == (3,)


def test_start_state_follows_eq17():
    core = LandingCore(2000, EnvConfig(ship="paper"), seeds=range(2000))
    core.reset_envs(np.arange(2000))
    rel = core.vehicle.pos_ned_m - core.pad.pos_ned_m
    assert np.abs(rel[:, :2]).max() <= 1.0 and np.abs(rel[:, :2]).max() > 0.95
    assert rel[:, 2].min() >= -11.0 and rel[:, 2].max() <= -9.0
    assert np.abs(core.vehicle.vel_ned_m_s).max() <= 0.5
    assert np.abs(core.vehicle.accel_ned_m_s2).max() <= 0.05
    assert np.all(core.vehicle.state[3:] == 0.0)


# Every per-step draw (gusts, lost commands, lost beacon fixes) and the heave history:
# a batch steps each slot's episode as the single env does.
DISTURBED = {
    "observation": "deckhistcmd26-v1",
    "obs_delay_s": (0.0, 0.1),
    "action_loss": (0.0, 0.3),
    "gust_m_s2": (0.0, 0.6),
    "beacon_loss": (0.0, 0.3),
}


@pytest.mark.parametrize(
    "scenario, extra",
    [
        ("paper-train", {}),
        ("seastate:4", {}),
        (("paper-train", "seastate:3"), {}),
        (("paper-train", "seastate:3"), DISTURBED),
    ],
)
def test_vec_env_equals_single_env(scenario, extra):
    n = 3
    vec = make_vec_env(n, ship=scenario, **extra)
    vec.seed(100)
    obs_vec = vec.reset()
    singles = [VSQPShipLandingEnv(ship=scenario, **extra) for _ in range(n)]
    obs = [s.reset(seed=100 + i)[0] for i, s in enumerate(singles)]
    np.testing.assert_array_equal(obs_vec, np.array(obs))
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(500):
        a = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        a[:, 2] = rng.uniform(-0.1, 0.6, n)  # mostly down: many episodes end
        obs_vec, rew_vec, done_vec, info_vec = vec.step(a)
        for i, env in enumerate(singles):
            o, r, term, trunc, info = env.step(a[i])
            assert done_vec[i] == (term or trunc)
            if term or trunc:
                ends += 1
                assert info_vec[i]["outcome"] == info["outcome"]
                np.testing.assert_array_equal(info_vec[i]["terminal_observation"], o)
                o, _ = env.reset()
            np.testing.assert_array_equal(obs_vec[i], o)
            assert rew_vec[i] == np.float32(r)
    assert ends > 5


def place(core, rel_pos, rel_vel):
    """Put slot 0 at a chosen state relative to the pad (pad state at its time)."""
    pad = core.pad
    core.vehicle.set_state(np.array([0]), pad.pos_ned_m[:1] + rel_pos, pad.vel_ned_m_s[:1] + rel_vel, np.zeros((1, 3)))


def one_step(rel_pos, rel_vel, **cfg):
    core = LandingCore(1, EnvConfig(ship="paper", **cfg), seeds=[0])
    core.reset_envs(np.array([0]))
    place(core, np.array([rel_pos]), np.array([rel_vel]))
    result = core.step(np.zeros((1, 3)))
    return core, result


def test_soft_touchdown_is_landed_with_metrics():
    core, result = one_step([0.1, 0.0, -0.12], [0.0, 0.0, 0.3])
    assert result["terminated"][0] and result["touchdown"][0]
    info = core.episode_infos(np.array([0]), result)[0]
    assert info["outcome"] == "landed"
    assert 0.0 <= info["v_rel_z"] <= 0.5 and info["d_xy"] == pytest.approx(0.1, abs=0.05)
    assert info["ttc"] == pytest.approx(0.1)
    assert info["v_dz"] == pytest.approx(abs(core.vehicle.vel_ned_m_s[0, 2]))


def test_hard_touchdown_is_crashed():
    core, result = one_step([0.0, 0.0, -0.3], [0.0, 0.0, 3.0])
    assert core.episode_infos(np.array([0]), result)[0]["outcome"] == "crashed"


def test_touchdown_off_the_pad_is_crashed():
    core, result = one_step([1.0, 0.0, -0.12], [0.0, 0.0, 0.3])
    assert core.episode_infos(np.array([0]), result)[0]["outcome"] == "crashed"


def test_leaving_the_area_is_out_of_bounds():
    core, result = one_step([10.5, 0.0, -5.0], [3.0, 0.0, 0.0])
    info = core.episode_infos(np.array([0]), result)[0]
    assert info["outcome"] == "out_of_bounds" and math.isnan(info["v_dz"])


def test_over_water_falls_to_the_sea():
    core, result = one_step([6.0, 0.0, 1.45], [0.0, 0.0, 1.0])
    assert result["touchdown"][0] and not result["landed"][0]


def test_step_limit_truncates():
    env = VSQPShipLandingEnv(ship="paper", max_episode_s=2.0, start_height_m=20.0)
    env.reset(seed=1)
    for _ in range(20):
        _, _, term, trunc, info = env.step(np.array([0.0, 0.0, -0.05], dtype=np.float32))
        assert not term
    assert trunc and info["outcome"] == "timeout" and info["episode"]["l"] == 20


def test_step_limit_ends_a_timed_layout_s_episode_with_its_penalty():
    """A layout that observes the time makes the limit part of the task: the episode
    terminates (SB3 must not bootstrap past it), still a timeout, with its penalty."""
    from training.env import VSQPShipLandingVecEnv

    reward = {"timeout_penalty": 40.0}
    for layout, final in (("deckhistcmd26-v1", True), ("deckhistcmdt27-v1", False)):
        venv = VSQPShipLandingVecEnv(1, ship="paper", max_episode_s=2.0, start_height_m=20.0, observation=layout)
        venv.core.cfg = replace(venv.core.cfg, reward=replace(venv.core.cfg.reward, **reward))
        venv.reset()
        for _ in range(20):
            obs, rew, done, infos = venv.step(np.array([[0.0, 0.0, -0.05]], dtype=np.float32))
        assert done[0] and infos[0]["outcome"] == "timeout" and rew[0] < -30.0
        assert infos[0]["TimeLimit.truncated"] is final
        if not final:
            assert infos[0]["terminal_observation"][-1] == pytest.approx(2.0)  # the time it ran out at


def test_config_rejects_unknown_and_bad_values():
    with pytest.raises(ValueError, match="env config: unknown key.*shipp"):
        env_config({"shipp": "paper"})
    with pytest.raises(ValueError, match="env config: unknown key.*k7"):
        env_config({"reward": {"k7": 1.0}})
    with pytest.raises(ValueError, match="unknown ship scenario"):
        make_vec_env(2, ship="ocean")
    with pytest.raises(ValueError, match="spectral"):
        make_vec_env(2, ship="spectral:1.0")
    with pytest.raises(ValueError, match="physics_substeps"):
        EnvConfig(physics_substeps=0)


def test_config_from_yaml_style_dict():
    cfg = env_config(
        {
            "ship": ["paper-train", "seastate:3"],
            "reward": {"combination": "R3", "k5": 10.0},
            "paper_ship": {"heave_amp_m": 0.5},
        }
    )
    assert cfg.ship == ("paper-train", "seastate:3")
    assert cfg.reward.k5 == 10.0 and cfg.paper_ship.heave_amp_m == 0.5


def test_recorded_scenario(usv_record_csv):
    env = VSQPShipLandingEnv(ship=f"csv:{usv_record_csv}")
    obs, _ = env.reset(seed=3)
    assert np.all(np.isfinite(obs))


def test_substeps_and_sixth_order_run():
    vec = make_vec_env(8, model_order=6, physics_substeps=10)
    vec.seed(0)
    vec.reset()
    for _ in range(50):
        obs, *_ = vec.step(np.zeros((8, 3), dtype=np.float32))
    assert np.all(np.isfinite(obs))


def test_sb3_ppo_learns_a_few_steps_on_the_vec_env():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    vec = VecNormalize(VecMonitor(make_vec_env(16, ship="paper-train")))
    model = PPO("MlpPolicy", vec, n_steps=32, batch_size=256, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=16 * 32 * 2)
    assert model.num_timesteps >= 1024


def test_beacon_pad_observation_is_what_the_companion_estimates():
    """pad_observation: beacon gives the policy the pad acceleration the companion's
    ShipEstimator makes from the beacon's cm/s velocities, not the model's exact one."""
    import pymap3d

    from companion.estimator import ShipEstimator
    from companion.observation import PAD_ACC_D, PAD_VEL_D

    origin = (51.9, 3.5, 5.0)
    core = LandingCore(1, EnvConfig(ship="paper", observation="deck12-v1"), seeds=[3])
    core.reset_envs(np.array([0]))
    est = ShipEstimator()
    est.set_origin(*origin)
    for i in range(30):
        if i:
            core.step(np.zeros((1, 3)))
        pad = core.pad
        lat, lon, alt = pymap3d.ned2geodetic(*pad.pos_ned_m[0], *origin)
        assert est.on_global_position(i * 0.1, lat, lon, alt, tuple(np.round(pad.vel_ned_m_s[0] * 100) / 100))
        assert core.obs[0, PAD_ACC_D] == pytest.approx(est.last.acc_ned_m_s2[2], abs=1e-6)
        assert core.obs[0, PAD_VEL_D] == pytest.approx(est.last.vel_ned_m_s[2], abs=1e-6)
    exact = LandingCore(1, EnvConfig(ship="paper", observation="deck12-v1", pad_observation="exact"), seeds=[3])
    exact.reset_envs(np.array([0]))
    for _ in range(29):
        exact.step(np.zeros((1, 3)))
    assert exact.obs[0, PAD_ACC_D] == pytest.approx(exact.pad.acc_ned_m_s2[0, 2], abs=1e-5)
    assert exact.obs[0, PAD_ACC_D] != pytest.approx(core.obs[0, PAD_ACC_D], abs=1e-4)
    with pytest.raises(ValueError, match="pad_observation"):
        EnvConfig(pad_observation="true")


def test_lost_beacon_fixes_are_predicted_as_the_companion_predicts_them():
    """beacon_loss: the fixes that arrive, fed to the companion's ShipEstimator, give the
    pad the env shows the policy at every step, lost fixes predicted alike."""
    import pymap3d

    from companion.estimator import ShipEstimator
    from companion.observation import PAD_ACC_D, PAD_VEL_D, REL_POS

    origin = (51.9, 3.5, 5.0)
    cfg = EnvConfig(ship="paper", observation="deck12-v1", beacon_loss=(0.4, 0.4))
    core = LandingCore(1, cfg, seeds=[3])
    core.reset_envs(np.array([0]))
    est = ShipEstimator()
    est.set_origin(*origin)
    ages = []
    for i in range(40):
        if i:
            core.step(np.zeros((1, 3)))
        ages.append(core.fix_age_s[0])
        if core.fix_age_s[0] == 0.0:  # this step's fix arrived
            pad = core.pad
            fix = pad.pos_ned_m[0].copy()
            fix[2] = np.round(fix[2] * 1000) / 1000  # GLOBAL_POSITION_INT's whole mm of height
            lat, lon, alt = pymap3d.ned2geodetic(*fix, *origin)
            assert est.on_global_position(i * 0.1, lat, lon, alt, tuple(np.round(pad.vel_ned_m_s[0] * 100) / 100))
        seen = est.state(i * 0.1)
        assert core.obs[0, PAD_VEL_D] == pytest.approx(seen.vel_ned_m_s[2], abs=1e-5)
        assert core.obs[0, PAD_ACC_D] == pytest.approx(seen.acc_ned_m_s2[2], abs=1e-5)
        rel = core.vehicle.pos_ned_m[0] - seen.pos_ned_m
        np.testing.assert_allclose(core.obs[0, REL_POS], rel, atol=1e-4)
    assert 0.2 < np.mean(np.array(ages) > 0) < 0.6 and max(ages) >= 0.2  # fixes lost, some in a row
    with pytest.raises(ValueError, match="beacon_loss"):
        EnvConfig(pad_observation="exact", beacon_loss=(0.1, 0.1))


def test_beacon_loss_leaves_other_episodes_alone():
    """The loss's uniform is drawn only when it is set: without it, the same episodes."""
    base = EnvConfig(ship="paper", observation="deck12-v1", obs_delay_s=(0.05, 0.05))
    obs, pos = _flown(base, LINK_ACTIONS)
    again, again_pos = _flown(replace(base, beacon_loss=(0.0, 0.0)), LINK_ACTIONS)
    np.testing.assert_array_equal(obs, again)
    lossy, lossy_pos = _flown(replace(base, beacon_loss=(0.5, 0.5)), LINK_ACTIONS)
    np.testing.assert_allclose(lossy_pos[0], pos[0])  # the same start
    assert not np.allclose(lossy[:, 9], obs[:, 9])  # the pad's velocity as last heard


@pytest.mark.parametrize("ship", ["paper", "seastate:4"])
def test_heave_history_is_the_pads_past_as_the_companion_interpolates_it(ship):
    """deckhist20-v1's last 8 values are the pad's down position 0.5-4 s ago minus now:
    from the ship model's past at the start, and what ShipEstimator.heave_history gives
    from the beacon's fixes; an observation delay ages them with the rest."""
    import pymap3d

    from companion.estimator import ShipEstimator
    from companion.observation import HEAVE_HIST, HEAVE_LAGS_S

    origin = (51.9, 3.5, 5.0)
    core = LandingCore(1, EnvConfig(ship=ship, observation="deckhist20-v1"), seeds=[3])
    core.reset_envs(np.array([0]))
    est = ShipEstimator()
    est.set_origin(*origin)
    lags = np.array(HEAVE_LAGS_S)

    def fix(t_s):
        pad = core.ship.state(np.array([t_s]), np.array([0]))
        lat, lon, alt = pymap3d.ned2geodetic(*pad.pos_ned_m[0], *origin)
        assert est.on_global_position(t_s, lat, lon, alt, tuple(pad.vel_ned_m_s[0]))

    for i in range(-45, 0):
        fix(0.1 * i)
    for i in range(30):
        if i:
            core.step(np.zeros((1, 3)))
        fix(0.1 * i)
        t = core.t_s[0]
        truth = core.ship.state(t - lags, np.zeros(8, dtype=np.intp)).pos_ned_m[:, 2] - core.pad.pos_ned_m[0, 2]
        np.testing.assert_allclose(core.obs[0, HEAVE_HIST], truth, atol=1e-5)
        np.testing.assert_allclose(core.obs[0, HEAVE_HIST], est.heave_history(t), atol=1e-5)
    assert np.ptp(core.obs[0, HEAVE_HIST]) > 0.05  # the deck moved
    late = LandingCore(1, EnvConfig(ship=ship, observation="deckhist20-v1", obs_delay_s=(0.1, 0.1)), seeds=[3])
    late.reset_envs(np.array([0]))
    for _ in range(29):
        late.step(np.zeros((1, 3)))
    t = late.t_s[0] - 0.1
    past = late.ship.state(np.append(t - lags, t), np.zeros(9, dtype=np.intp)).pos_ned_m[:, 2]
    truth = past[:-1] - past[-1]
    np.testing.assert_allclose(late.obs[0, HEAVE_HIST], truth, atol=1e-5)


@pytest.mark.parametrize(
    "layout", ["deck12-v1", "deckhist20-v1", "deckcmd18-v1", "deckhistcmd26-v1", "deckhistcmdt27-v1"]
)
@pytest.mark.parametrize("delay", [0.0, 0.05])
def test_the_policy_law_sees_what_the_env_observes(layout, delay):
    """PpoGuidance builds its observation from what guidance is shown plus its own memory
    of the commands it gave; for every layout that is the env's observation, step by step."""
    _law_against_env(layout, delay, "policy")


@pytest.mark.parametrize("delay", [0.0, 0.05])
def test_a_pd_horizontal_is_flown_alike_by_the_law_and_the_env(delay):
    """A ``pd-v1`` policy: the law replaces the network's N and E with the PD on what it
    observes, the env (training) replaces the action's N and E on its last observation;
    the two fly the same commands, step by step."""
    _law_against_env("deckhistcmdt27-v1", delay, "pd-v1")


def _law_against_env(layout: str, delay: float, horizontal: str) -> None:
    from dataclasses import replace

    from companion.guidance import PpoGuidance
    from companion.observation import get_layout, horizontal_pd
    from companion.policy import Policy

    size, rng = get_layout(layout).size, np.random.default_rng(2)
    w = (rng.normal(size=(16, size)) * 0.3, rng.normal(size=(3, 16)))
    policy = Policy(layout, "tanh", w, (np.zeros(16), np.zeros(3)), np.zeros(size), np.ones(size), 10.0, 1e-8)
    policy = replace(policy, horizontal=horizontal)
    cfg = EnvConfig(
        ship="seastate:4",
        observation=layout,
        obs_delay_s=(delay, delay),
        action_delay_s=(delay, delay),
        horizontal=horizontal,
    )
    core = LandingCore(3, cfg, seeds=[1, 2, 3])
    core.reset_envs(np.arange(3))
    law = PpoGuidance(policy, 3)
    law.reset(np.arange(3))
    for _ in range(20):
        np.testing.assert_allclose(law.observe(core.seen()), core.obs, atol=1e-5)
        accel = law.accel(core.seen(), cfg.dt_s)
        action = accel_to_action(accel)
        if horizontal == "pd-v1":
            np.testing.assert_allclose(accel[:, :2], horizontal_pd(core.obs), atol=1e-6)
            action[:, :2] = rng.uniform(-1, 1, (3, 2))  # the env ignores the action's N and E
        core.step(action)
    if get_layout(layout).has("prev_cmd_ned"):
        sent = core.obs[:, get_layout(layout).slice("prev_cmd_ned")]
        np.testing.assert_allclose(sent[:, :3], accel, atol=1e-5)
        assert np.abs(sent).max() > 0.1 and np.allclose(action_to_accel(accel_to_action(accel)), accel)
    if get_layout(layout).has("elapsed_s"):
        np.testing.assert_allclose(core.obs[:, -1], 2.0, rtol=1e-6)  # 20 steps of 0.1 s
        law.reset(np.array([1]))
        assert law.observe(core.seen())[1, -1] == 0.0 and law.observe(core.seen())[0, -1] > 1.9


def _flown(cfg: EnvConfig, actions: np.ndarray, seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Observations and vehicle positions of one episode flown with ``actions``, step by step."""
    core = LandingCore(1, cfg, seeds=[seed])
    core.reset_envs(np.array([0]))
    obs, pos = [core.obs[0].copy()], [core.vehicle.pos_ned_m[0].copy()]
    for a in actions:
        core.step(a[None])
        obs.append(core.obs[0].copy())
        pos.append(core.vehicle.pos_ned_m[0].copy())
    return np.array(obs), np.array(pos)


LINK_ACTIONS = np.random.default_rng(1).uniform(-1, 1, (30, 3))


def test_observation_delay_of_one_step_shows_the_previous_step():
    clean_obs, clean_pos = _flown(EnvConfig(ship="paper", observation="deck12-v1"), LINK_ACTIONS)
    late = EnvConfig(ship="paper", observation="deck12-v1", obs_delay_s=(0.1, 0.1))
    late_obs, late_pos = _flown(late, LINK_ACTIONS)
    np.testing.assert_allclose(late_pos, clean_pos)  # the same episode, flown the same
    np.testing.assert_allclose(late_obs[1:], clean_obs[:-1], rtol=1e-6, atol=1e-6)
    half = EnvConfig(ship="paper", observation="deck12-v1", obs_delay_s=(0.05, 0.05))
    half_obs, _ = _flown(half, LINK_ACTIONS)
    np.testing.assert_allclose(half_obs[1:], (clean_obs[1:] + clean_obs[:-1]) / 2, rtol=1e-5, atol=1e-5)


def test_an_older_acceleration_shows_the_previous_step_in_its_fields_only():
    """accel_age_s ages the vehicle's measured acceleration (deck12-v1 indices 6-8) beyond
    the rest of the observation, as the companion's 20 Hz IMU samples are on a link."""
    clean_obs, clean_pos = _flown(EnvConfig(ship="paper", observation="deck12-v1"), LINK_ACTIONS)
    aged = EnvConfig(ship="paper", observation="deck12-v1", accel_age_s=(0.1, 0.1))
    aged_obs, aged_pos = _flown(aged, LINK_ACTIONS)
    np.testing.assert_allclose(aged_pos, clean_pos)  # the same episode, flown the same
    acc = slice(6, 9)
    np.testing.assert_allclose(aged_obs[1:, acc], clean_obs[:-1, acc], rtol=1e-6, atol=1e-6)
    assert np.abs(aged_obs[1:, acc] - clean_obs[1:, acc]).max() > 0.1  # it is not the current one
    rest = np.r_[0:6, 9:12]
    np.testing.assert_allclose(aged_obs[:, rest], clean_obs[:, rest], rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="accel_age_s"):
        EnvConfig(accel_age_s=(0.0, 0.5))


def test_action_delay_of_one_step_flies_the_previous_command():
    shifted = np.vstack([np.zeros((1, 3)), LINK_ACTIONS[:-1]])
    _, clean_pos = _flown(EnvConfig(ship="paper"), shifted)
    _, late_pos = _flown(EnvConfig(ship="paper", action_delay_s=(0.1, 0.1)), LINK_ACTIONS)
    np.testing.assert_allclose(late_pos, clean_pos, atol=1e-9)
    _, unshifted = _flown(EnvConfig(ship="paper"), LINK_ACTIONS)
    assert not np.allclose(late_pos, unshifted)


def test_lost_commands_keep_the_previous_one():
    _, idle_pos = _flown(EnvConfig(ship="paper"), np.zeros_like(LINK_ACTIONS))
    _, lost_pos = _flown(EnvConfig(ship="paper", action_loss=(1.0, 1.0)), LINK_ACTIONS)
    np.testing.assert_allclose(lost_pos, idle_pos, atol=1e-9)  # every command lost: it flies the initial zero
    some = EnvConfig(ship="paper", action_loss=(0.3, 0.3))
    _, some_pos = _flown(some, LINK_ACTIONS)
    _, again = _flown(some, LINK_ACTIONS)
    np.testing.assert_allclose(some_pos, again)  # the losses are seeded
    assert not np.allclose(some_pos, idle_pos) and not np.allclose(
        some_pos, _flown(EnvConfig(ship="paper"), LINK_ACTIONS)[1]
    )


def test_link_ranges_are_checked():
    with pytest.raises(ValueError, match="obs_delay_s"):
        EnvConfig(obs_delay_s=(0.1, 0.05))
    with pytest.raises(ValueError, match="action_delay_s"):
        EnvConfig(action_delay_s=(0.0, 0.5))
    with pytest.raises(ValueError, match="action_loss"):
        EnvConfig(action_loss=(-0.1, 0.2))
    assert env_config({"obs_delay_s": [0.0, 0.1]}).obs_delay_s == (0.0, 0.1)


def test_with_physics_substeps_a_command_delay_is_a_transport_delay():
    """At 10 physics steps per guidance step, a 30 ms delay flies the previous command for
    3 physics steps and the new one for 7, as a SITL holding the last setpoint does."""
    from sitl.vehicle import VehicleBatch

    cfg = EnvConfig(ship="paper", physics_substeps=10, action_delay_s=(0.03, 0.03))
    core = LandingCore(1, cfg, seeds=[5])
    core.reset_envs(np.array([0]))
    twin = VehicleBatch(1, cfg.model_order, cfg.dt_s / 10)
    twin.state = core.vehicle.state.copy()
    previous = np.zeros((1, 3))
    for action in LINK_ACTIONS[:15]:
        core.step(action[None])
        command = action_to_accel(action[None])
        for i in range(10):
            twin.step(previous if i < 3 else command)
        previous = command
        np.testing.assert_allclose(core.vehicle.state, twin.state, atol=1e-12)
    averaged = EnvConfig(ship="paper", physics_substeps=1, action_delay_s=(0.03, 0.03))
    assert not np.allclose(_flown(averaged, LINK_ACTIONS)[1], _flown(cfg, LINK_ACTIONS)[1], atol=1e-4)


def test_with_physics_substeps_a_touchdown_is_judged_where_it_reaches_the_deck():
    """At 10 physics steps per guidance step the impact is the relative speed at the first
    physics step at the landing height (the SITL's contact), not at the step's end, when
    a vehicle accelerating down has closed faster still."""
    from sitl.vehicle import VehicleBatch

    cfg = EnvConfig(ship="seastate:4", physics_substeps=10, start_height_m=1.0, start_vel_spread_m_s=0.0)
    core = LandingCore(1, cfg, seeds=[3])
    core.reset_envs(np.array([0]))
    twin = VehicleBatch(1, cfg.model_order, cfg.dt_s / 10)
    twin.state = core.vehicle.state.copy()
    down = np.array([[0.0, 0.0, 1.0]])  # full acceleration down
    t0, judged = float(core.ship.t_s[0]), None
    for step in range(40):
        result = core.step(down)
        for i in range(10):
            twin.step(action_to_accel(down))
            pad = core.ship.state(np.array([t0 + (step * 10 + i + 1) * cfg.dt_s / 10]), np.array([0]))
            rel = twin.pos_ned_m[0] - pad.pos_ned_m[0]
            closing = abs(twin.vel_ned_m_s[0, 2] - pad.vel_ned_m_s[0, 2])
            if judged is None and -rel[2] <= cfg.landing_height_m:
                judged = closing
        at_end = closing
        if result["touchdown"][0]:
            break
    assert result["touchdown"][0] and judged is not None
    np.testing.assert_allclose(result["v_rel_z"][0], judged, atol=2e-3)
    assert at_end - judged > 0.02  # the step's end would have judged it harder


@pytest.mark.parametrize("extra", [{"observation": "deckhistcmd26-v1"}, DISTURBED])
def test_what_a_few_slots_see_is_their_share_of_what_all_see(extra):
    core = LandingCore(5, EnvConfig(ship=("paper-train", "seastate:3"), **extra), seeds=range(5))
    core.reset_envs(np.arange(5))
    for _ in range(12):
        core.step(np.full((5, 3), 0.2))
    rows = np.array([3, 1])
    for few, every in zip(core.seen(rows), core.seen(), strict=True):
        np.testing.assert_array_equal(few, every[rows])


def test_an_episode_stepped_past_its_limit_reuses_its_draws():
    """Evaluation may step finished slots on; their per-step draws wrap round."""
    cfg = EnvConfig(ship="paper", max_episode_s=1.0, **DISTURBED)
    core = LandingCore(2, cfg, seeds=[1, 2])
    core.reset_envs(np.arange(2))
    for _ in range(3 * cfg.max_steps):
        core.step(np.zeros((2, 3)))
    assert np.all(np.isfinite(core.obs))
