import numpy as np
import pytest

from training.rewards import (
    COMBINATIONS,
    RewardConfig,
    distances,
    paper_reward,
    r_c1,
    r_c2,
    r_p,
    r_v,
    step_reward,
)

OLD_POS = np.array([[3.0, 4.0, -10.0]])  # horizontal 5 m, 10 m up
NEW_POS = np.array([[0.0, 3.0, -8.0]])  # horizontal 3 m, 8 m up
OLD_VEL = np.array([[1.0, 0.0, 2.0]])
NEW_VEL = np.array([[0.6, 0.8, 0.5]])  # horizontal 1.0, vertical 0.5
CFG = RewardConfig(k1=2.0, k2=1.0, k3=3.0, k4=4.0, k5=5.0, k6=6.0, h_t_m=4.0)
OLD = distances(OLD_POS, OLD_VEL)
NEW = distances(NEW_POS, NEW_VEL)


def test_distances():
    np.testing.assert_allclose(OLD[:, 0], [10.0, 5.0, 2.0, 1.0])
    np.testing.assert_allclose(NEW[:, 0], [8.0, 3.0, 0.5, 1.0])


def test_position_reward_eq13():
    # k1 (10 - 8) + k2 (5 - 3)
    assert r_p(CFG, OLD, NEW)[0] == pytest.approx(2 * 2 + 1 * 2)


def test_velocity_reward_eq14():
    # [k1 (2 - 0.5) + k2 (1 - 1)] (h_t + h) / h_t with h = 8
    assert r_v(CFG, OLD, NEW, np.array([8.0]))[0] == pytest.approx((2 * 1.5 + 0.0) * (4 + 8) / 4)


def test_collision_penalties_eq15_eq16():
    assert r_c1(CFG, NEW_VEL)[0] == pytest.approx(3 * 0.5**2 + 4 * 1.0**2)
    assert r_c2(CFG, np.array([0.3]), np.array([-0.2]))[0] == pytest.approx(5 * 0.09 + 6 * 0.04)


def reward(cfg, touchdown=False, landed=False, crashed=False, out=False, timeout=False):
    b = np.array
    flags = [b([touchdown]), b([landed]), b([crashed]), b([out]), b([timeout])]
    return step_reward(cfg, OLD, NEW, b([8.0]), NEW_VEL, b([0.3]), b([-0.2]), *flags)[0]


@pytest.mark.parametrize("name", sorted(COMBINATIONS))
def test_combinations_table1(name):
    cfg = RewardConfig(combination=name, k1=2.0, k2=1.0, k3=3.0, k4=4.0, k5=5.0, k6=6.0, h_t_m=4.0)
    terms = COMBINATIONS[name]
    rp, rv = 6.0, (2 * 1.5) * 3.0
    c1, c2 = 3 * 0.25 + 4 * 1.0, 5 * 0.09 + 6 * 0.04
    flight = rp + (rv if "R_v" in terms else 0.0)
    assert reward(cfg) == pytest.approx(flight)  # no collision term in flight
    hit = flight - (c1 if "R_c1" in terms else 0.0) - (c2 if "R_c2" in terms else 0.0)
    assert reward(cfg, touchdown=True, landed=True) == pytest.approx(hit)


def test_r_final_is_eq20():
    cfg = RewardConfig()
    assert (cfg.combination, cfg.k1, cfg.k2, cfg.k5, cfg.k6) == ("R_final", 1.0, 2.0, 25.0, 25.0)
    assert COMBINATIONS["R_final"] == ("R_p", "R_v", "R_c2")
    assert paper_reward("R5").k5 == 1.0 and paper_reward("R5", k5=50.0, k6=50.0).k6 == 50.0


def test_extensions_default_off_and_apply():
    base = reward(CFG, touchdown=True, landed=True)
    cfg = RewardConfig(
        k1=2.0,
        k2=1.0,
        k3=3.0,
        k4=4.0,
        k5=5.0,
        k6=6.0,
        h_t_m=4.0,
        landing_bonus=10.0,
        crash_penalty=7.0,
        out_of_bounds_penalty=3.0,
        time_penalty=0.01,
        timeout_penalty=5.0,
    )
    assert reward(cfg, touchdown=True, landed=True) == pytest.approx(base + 10.0 - 0.01)
    assert reward(cfg, touchdown=True, crashed=True) == pytest.approx(base - 7.0 - 0.01)
    assert reward(cfg, out=True) == pytest.approx(reward(CFG) - 3.0 - 0.01)
    assert reward(cfg, timeout=True) == pytest.approx(reward(CFG) - 5.0 - 0.01)


def test_linear_touchdown_penalties():
    cfg = RewardConfig(combination="R1", k1=2.0, k2=1.0, k_vdz_lin=10.0, k_vrel_lin=4.0, k_dxy_lin=2.0)
    flight = reward(cfg)
    # |v_dz| = 0.3, |v_rel_z| = 0.5, d_xy = 3
    assert reward(cfg, touchdown=True, landed=True) == pytest.approx(flight - 10 * 0.3 - 4 * 0.5 - 2 * 3.0)


def test_the_descent_time_penalty_counts_only_over_its_height():
    cfg = RewardConfig(combination="R1", high_time_penalty=0.1, high_height_m=2.0)
    heights = np.array([8.0, 2.5, 2.0, 0.5])
    n = heights.size
    off, no = np.zeros(n, bool), RewardConfig(combination="R1")
    args = (np.repeat(OLD, n, axis=1), np.repeat(NEW, n, axis=1), heights, np.repeat(NEW_VEL, n, axis=0))
    rest = (np.full(n, 0.3), np.full(n, -0.2), off, off, off, off)
    diff = step_reward(no, *args, *rest) - step_reward(cfg, *args, *rest)
    np.testing.assert_allclose(diff, [0.1, 0.1, 0.0, 0.0])


def test_batched_reward_applies_collision_only_where_touched():
    old = np.repeat(OLD, 3, axis=1)
    new = np.repeat(NEW, 3, axis=1)
    vel = np.repeat(NEW_VEL, 3, axis=0)
    t = np.array([False, True, False])
    r = step_reward(
        CFG,
        old,
        new,
        np.full(3, 8.0),
        vel,
        np.full(3, 0.3),
        np.full(3, -0.2),
        t,
        t,
        np.zeros(3, bool),
        np.zeros(3, bool),
    )
    assert r[0] == r[2] and r[1] < r[0]


def test_bad_reward_config():
    with pytest.raises(ValueError, match="unknown reward combination"):
        RewardConfig(combination="R6")


def test_per_ship_vdz_penalty_charges_each_episode_its_own_ships_weight():
    """``k_vdz_ship`` over a mixed ship list: the same episodes flown with and without it
    differ, at touchdown, by the weight of the ship each was drawn from times its |v_dz|."""
    from companion.guidance import PidRel
    from companion.observation import accel_to_action
    from training.env import LandingCore, env_config

    ships = ["paper-train", "seastate:3"]
    n = 24
    returns, infos = [], []
    for weights in ((), (50.0, 0.0)):
        cfg = env_config({"ship": ships, "reward": {"combination": "R4"}})
        core = LandingCore(n, cfg, seeds=list(range(n)))
        core.reset_envs(np.arange(n))
        # set after the env is built, as vsqp-train's curriculum stages change its config
        core.cfg = cfg = env_config(cfg, reward={"combination": "R4", "k_vdz_ship": list(weights)})
        law, done, ended = PidRel(n), np.zeros(n, bool), [None] * n
        for _ in range(cfg.max_steps):
            result = core.step(accel_to_action(law.accel(core.seen(), cfg.dt_s)))
            new = np.flatnonzero(~done & (result["terminated"] | result["truncated"]))
            for i, info in zip(new.tolist(), core.episode_infos(new, result), strict=True):
                ended[i] = info
            done[new] = True
            if done.all():
                break
        component = core.ship.component.copy()
        returns.append(np.array([e["episode"]["r"] for e in ended]))
        infos.append(ended)
    assert set(component.tolist()) == {0, 1}  # both ships drawn
    v_dz = np.nan_to_num(np.abs([e["v_dz"] for e in infos[0]]))
    assert (v_dz[component == 0] > 0).any()
    np.testing.assert_allclose(
        returns[0] - returns[1], np.where(component == 0, 50.0 * v_dz, 0.0), rtol=1e-5, atol=1e-4
    )


def test_per_ship_vdz_penalty_refuses_a_bad_list():
    from training.env import env_config

    with pytest.raises(ValueError, match="one value per ship"):
        env_config({"ship": ["paper-train", "seastate:3"], "reward": {"k_vdz_ship": [1.0]}})
    with pytest.raises(ValueError, match="non-negative"):
        RewardConfig(k_vdz_ship=(1.0, -2.0))
