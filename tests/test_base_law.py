"""A policy on a base law (``base: crest-hold-v1``): the command is the law's plus the
network's, alike in the env that trains it, in the companion's law, and in the file."""

import json
from dataclasses import replace

import numpy as np
import pytest
import yaml

from companion.guidance import CREST_HOLD_V1, CrestHover, PpoGuidance
from companion.observation import ACCEL_LIMIT_NED_M_S2, action_to_accel, get_layout
from companion.policy import Policy, PolicyFileError, load_policy, save_policy
from training import train
from training.env import EnvConfig, LandingCore, env_config
from training.evaluate import run_episodes, scenario_config, summarise

LAYOUT = "deckcrestt29-v3"


def _policy(scale: float, seed: int = 2) -> Policy:
    size, rng = get_layout(LAYOUT).size, np.random.default_rng(seed)
    w = (rng.normal(size=(16, size)) * 0.3, rng.normal(size=(3, 16)) * scale)
    return Policy(
        LAYOUT, "tanh", w, (np.zeros(16), np.zeros(3)), np.zeros(size), np.ones(size), 10.0, 1e-8, base="crest-hold-v1"
    )


def test_a_nil_residual_flies_exactly_as_the_base_law():
    """With every output zero the file is the law: the same outcomes and touchdowns as
    CrestHover on the layout's own fit, episode by episode."""
    nil = _policy(0.0)
    for scenario in ("paper", "seastate:5"):
        cfg = scenario_config(scenario)
        got = run_episodes(lambda n: PpoGuidance(nil, n), cfg, 24, 0)[0]
        want = run_episodes(lambda n: CrestHover(n, fit=get_layout(LAYOUT).crest_fit, **CREST_HOLD_V1), cfg, 24, 0)[0]
        assert [g["outcome"] for g in got] == [w["outcome"] for w in want]
        np.testing.assert_array_equal([g["v_dz"] for g in got], [w["v_dz"] for w in want])
    assert summarise(got)["outcomes"]["landed"] > 0


@pytest.mark.parametrize("delay", [0.0, 0.05])
def test_the_env_adds_the_base_law_as_the_companion_does(delay):
    """The env (training) adds the law to the action on what the policy saw; the
    companion's law adds it to the network's command: step by step the same commands,
    through the crest fit's start and a slot reset mid-run, with lost commands and a delayed link."""
    policy = _policy(0.3)
    cfg = EnvConfig(
        ship="paper",
        observation=LAYOUT,
        action_loss=(0.2, 0.2),
        base="crest-hold-v1",
        obs_delay_s=(delay, delay),
        action_delay_s=(delay, delay),
    )
    core = LandingCore(3, cfg, seeds=[1, 2, 3])
    core.reset_envs(np.arange(3))
    law = PpoGuidance(policy, 3)
    law.reset(np.arange(3))
    differ = 0.0
    for step in range(120):  # 12 s: the fit starts at 6 s
        if step in (40, 95):  # one slot starts again mid-run, as the VecEnv resets a finished episode
            core.reset_envs(np.array([1]))
            law.reset(np.array([1]))
        accel = law.accel(core.seen(), cfg.dt_s)
        action = policy.act(core.obs)
        core.step(action)
        np.testing.assert_allclose(core.sent[:, 0], accel, atol=1e-6)
        differ = max(differ, np.abs(accel - action_to_accel(action)).max())
        assert np.all(np.abs(accel) <= ACCEL_LIMIT_NED_M_S2 + 1e-12)
    assert differ > 0.5  # the law's part is not small


def test_the_base_key_round_trips_and_bad_ones_are_refused(tmp_path):
    policy = _policy(0.3)
    path = save_policy(tmp_path / "base.npz", policy)
    back = load_policy(path)
    assert back.base == "crest-hold-v1"
    np.testing.assert_allclose(back.act(np.ones(back.obs_size)), policy.act(np.ones(back.obs_size)), atol=1e-6)
    assert load_policy(save_policy(tmp_path / "none.npz", replace(policy, base="none"))).base == "none"
    with pytest.raises(PolicyFileError, match="unknown base law 'pid-rel'"):
        replace(policy, base="pid-rel", path="x.npz")
    with pytest.raises(PolicyFileError, match="horizontal must be policy, not pd-v1"):
        replace(policy, horizontal="pd-v1")
    size = get_layout("deck12-v1").size
    with pytest.raises(PolicyFileError, match="needs a deck_crest layout"):
        Policy(
            "deck12-v1",
            "tanh",
            (np.zeros((3, size)),),
            (np.zeros(3),),
            np.zeros(size),
            np.ones(size),
            10.0,
            1e-8,
            base="crest-hold-v1",
        )
    with pytest.raises(ValueError, match="needs a deck_crest layout"):
        env_config({"observation": "deck12-v1", "base": "crest-hold-v1"})
    with pytest.raises(ValueError, match="horizontal must be policy"):
        env_config({"observation": LAYOUT, "base": "crest-hold-v1", "horizontal": "pd-v1"})
    with pytest.raises(ValueError, match="samples the deck every 0.1 s"):
        env_config({"observation": LAYOUT, "base": "crest-hold-v1", "dt_s": 0.05})
    with pytest.raises(train.ConfigError, match="warm_start .* a residual"):
        train.train_config(
            {"env": {"observation": LAYOUT, "base": "crest-hold-v1"}, "run": {"warm_start": "crest-hover"}}
        )


def test_tools_that_fly_the_network_alone_refuse_a_base_file(tmp_path):
    """The trim and the observation replay model the network's command alone: a file on a
    base law is refused with its name, not measured wrongly."""
    from tools.loop_check import LoopCheckError
    from tools.obs_replay import replay
    from training.trim import measure_trim

    policy = replace(_policy(0.3), path="base.npz")
    with pytest.raises(ValueError, match="base.npz: its base law crest-hold-v1"):
        measure_trim(policy, 4)
    (tmp_path / "summary.json").write_text(json.dumps({"guidance": "ppo"}))
    with pytest.raises(LoopCheckError, match="base.npz: a policy on the base law"):
        replay(tmp_path, tmp_path / "truth.csv", policy)


def test_a_fresh_run_on_a_base_law_starts_as_the_law_and_exports_the_sum(tmp_path):
    """vsqp-train with env.base: the residual starts nil (the first rollouts fly the law),
    the critic learns alone first, the file names its base; a file on another base than the
    config's is refused for a fine-tune."""
    cfg = {
        "env": {
            "ship": ["paper-train", "seastate:3"],
            "observation": LAYOUT,
            "base": "crest-hold-v1",
            "reward": {"combination": "R4"},
        },
        "ppo": {"n_envs": 16, "n_steps": 32, "batch_size": 256, "n_epochs": 1},
        "run": {
            "total_timesteps": 512,
            "seed": 3,
            "checkpoint_every": 0,
            "eval_episodes": 4,
            "critic_warmup_steps": 512,
        },
    }
    path = tmp_path / "base.yaml"
    path.write_text(yaml.safe_dump(cfg))
    config = train.load_train_config(path)
    from training.env import make_vec_env

    model = train._new_model(
        train._new_normalisation(make_vec_env(16, **config.env.__dict__), config.ppo), config, tmp_path / "m"
    )
    train.start_on_base(model, replace(config, run=replace(config.run, critic_warmup_steps=0)))
    obs = np.random.default_rng(1).normal(size=(50, get_layout(LAYOUT).size)).astype(np.float32)
    assert np.all(model.predict(obs, deterministic=True)[0] == 0.0)
    out = tmp_path / "run"
    assert train.main(["--config", str(path), "--out", str(out), "--no-progress"]) == 0
    exported = load_policy(out / "policy.npz")
    assert exported.base == "crest-hold-v1" and exported.layout == LAYOUT
    summary = json.loads((out / "eval.json").read_text())
    assert summary["steps"] >= 512 + 512  # the critic's steps and PPO's
    plain_path = tmp_path / "plain.yaml"
    plain_path.write_text(yaml.safe_dump({**cfg, "env": {**cfg["env"], "base": "none"}}))
    with pytest.raises(train.ConfigError, match="model.zip: trained on the base law crest-hold-v1"):
        train.run(train.load_train_config(plain_path), tmp_path / "r2", resume=out / "model.zip", progress_bar=False)
    with pytest.raises(train.ConfigError, match="base law crest-hold-v1, the config's env.base is none"):
        plain = replace(config, env=replace(config.env, base="none"))
        train.from_policy_file(out / "policy.npz", make_vec_env(16, **plain.env.__dict__), plain, tmp_path / "m2")
