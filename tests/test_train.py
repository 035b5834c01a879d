"""vsqp-train, the policy file and its numpy forward, vsqp-eval and vsqp-study, on tiny budgets."""

import json

import numpy as np
import pytest
import yaml

from companion.observation import ACCEL_LIMIT_NED_M_S2
from companion.policy import PolicyFileError, load_policy, save_policy
from training import eval_cli, study, train

pytestmark = pytest.mark.timeout(600)

TINY = {
    "env": {
        "ship": ["paper-train", "seastate:3"],
        "observation": "deck12-v1",
        "reward": {"combination": "R4", "landing_bonus": 5.0},
    },
    "ppo": {"n_envs": 16, "n_steps": 32, "batch_size": 256, "n_epochs": 1},
    "run": {
        "total_timesteps": 1024,
        "seed": 3,
        "checkpoint_every": 512,
        "eval_episodes": 4,
        "eval_scenarios": ["paper"],
        "stages": [{"timesteps": 512, "reward": {"near_deck_k": 1.0}}],
    },
}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    cfg_path = root / "tiny.yaml"
    cfg_path.write_text(yaml.safe_dump(TINY))
    out = root / "run"
    assert train.main(["--config", str(cfg_path), "--out", str(out), "--no-progress"]) == 0
    return cfg_path, out


def test_run_directory_has_everything(trained):
    _, out = trained
    for name in ("config.yaml", "command.txt", "model.zip", "vecnormalize.pkl", "policy.npz", "eval.json"):
        assert (out / name).exists(), name
    assert any((out / "tb").iterdir())
    assert any((out / "checkpoints").glob("model_*_steps.zip"))
    summary = json.loads((out / "eval.json").read_text())
    assert summary["steps"] >= 1024 + 512 and summary["evaluations"][0]["episodes"] == 4  # both stages ran
    resolved = train.load_train_config(out / "config.yaml")
    assert resolved.run.seed == 3 and resolved.env.reward.landing_bonus == 5.0


def test_numpy_policy_equals_sb3_predict(trained):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from training.env import make_vec_env

    _, out = trained
    model = PPO.load(out / "model.zip", device="cpu")
    vec = VecNormalize.load(str(out / "vecnormalize.pkl"), make_vec_env(2, observation="deck12-v1"))
    policy = load_policy(out / "policy.npz")
    obs = np.random.default_rng(0).normal(scale=[5, 5, 8, 2, 2, 2, 1, 1, 1, 1, 1, 1], size=(2000, 12))
    obs = obs.astype(np.float32)
    sb3, _ = model.predict(vec.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(policy.act(obs), sb3, atol=1e-5)


def test_resume_from_checkpoint(trained, tmp_path):
    cfg_path, out = trained
    ckpt = sorted((out / "checkpoints").glob("model_*_steps.zip"))[0]
    resumed = tmp_path / "resumed"
    assert (
        train.main(
            [
                "--config",
                str(cfg_path),
                "--out",
                str(resumed),
                "--resume",
                str(ckpt),
                "--total-timesteps",
                "512",
                "--no-progress",
            ]
        )
        == 0
    )
    steps = json.loads((resumed / "eval.json").read_text())["steps"]
    assert steps > int(ckpt.stem.split("_")[1])


@pytest.mark.parametrize("layout", ["deckhist20-v1", "deckhistcmd26-v1"])
def test_resume_widens_to_a_longer_layout_acting_as_before(trained, tmp_path, layout):
    """Resuming a deck12 model with a longer layout's config widens it: the same actions
    on the first 12 inputs whatever the new ones hold (zero weights on them), the new
    inputs' normalisation measured, and training then goes on. A layout that does not
    extend deck12 is refused."""
    import pickle
    from dataclasses import asdict

    from stable_baselines3 import PPO

    from training.env import make_vec_env

    _, out = trained
    wide_cfg = {**TINY, "env": {**TINY["env"], "observation": layout}}
    cfg_path = tmp_path / "wide.yaml"
    cfg_path.write_text(yaml.safe_dump(wide_cfg))
    cfg = train.load_train_config(cfg_path)
    old = PPO.load(out / "model.zip", device="cpu")
    with (out / "vecnormalize.pkl").open("rb") as f:
        old_vec = pickle.load(f)
    venv = make_vec_env(16, **asdict(cfg.env))
    model, vec = train.widen(old, old_vec, venv, cfg, tmp_path / "w")
    size = venv.observation_space.shape[0]
    obs = np.random.default_rng(1).normal(scale=2.0, size=(500, size)).astype(np.float32)
    new_a, _ = model.predict(vec.normalize_obs(obs), deterministic=True)
    old_a, _ = old.predict(old_vec.normalize_obs(obs[:, :12]), deterministic=True)
    np.testing.assert_allclose(new_a, old_a, atol=1e-6)
    np.testing.assert_array_equal(vec.obs_rms.mean[:12], old_vec.obs_rms.mean)
    assert np.all(vec.obs_rms.var[12:] > 1e-3)  # measured on the deck's motion, not left at 1 or 0
    assert np.all(vec.obs_rms.var[12:] != 1.0)
    wide = tmp_path / "wide"
    argv = ["--config", str(cfg_path), "--out", str(wide), "--resume", str(out / "model.zip"), "--no-progress"]
    assert train.main([*argv, "--total-timesteps", "512"]) == 0
    assert load_policy(wide / "policy.npz").layout == layout
    narrow = {**TINY, "env": {**TINY["env"], "observation": "paper9-v1"}}
    cfg_path.write_text(yaml.safe_dump(narrow))
    with pytest.raises(train.ConfigError, match="cannot widen"):
        train.run(train.load_train_config(cfg_path), tmp_path / "narrow", resume=out / "model.zip", progress_bar=False)


def test_resume_from_the_shipped_policy_file(tmp_path):
    """A policy file has no critic: the model takes the file's actor and normalisation
    (the same actions), a new critic learns alone first (the actor unchanged), then both
    train. A file whose layout or network the config does not match is refused."""
    from dataclasses import asdict, replace

    from companion.policy import SHIPPED_POLICY
    from training.env import make_vec_env

    shipped = load_policy(SHIPPED_POLICY)
    cfg_dict = {
        **TINY,
        "env": {**TINY["env"], "observation": shipped.layout},
        "run": {**TINY["run"], "total_timesteps": 512, "stages": [], "critic_warmup_steps": 1024},
    }
    cfg_path = tmp_path / "fine.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg_dict))
    cfg = train.load_train_config(cfg_path)
    venv = make_vec_env(16, **asdict(cfg.env))
    cold = replace(cfg, run=replace(cfg.run, critic_warmup_steps=0))
    model, vec = train.from_policy_file(SHIPPED_POLICY, venv, cold, tmp_path / "m")
    obs = np.random.default_rng(4).normal(scale=2.0, size=(500, venv.observation_space.shape[0])).astype(np.float32)
    sb3, _ = model.predict(vec.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(sb3, shipped.act(obs), atol=1e-5)  # the file's actor and normalisation
    critic = model.policy.value_net.weight.detach().clone()
    model, vec = train.from_policy_file(SHIPPED_POLICY, venv, cfg, tmp_path / "m")
    actor = [m for m in model.policy.mlp_extractor.policy_net if hasattr(m, "weight")] + [model.policy.action_net]
    for lin, w in zip(actor, shipped.weights, strict=True):
        np.testing.assert_allclose(lin.weight.detach().numpy(), w, atol=1e-7)  # frozen through the warm-up
    assert not np.allclose(model.policy.value_net.weight.detach(), critic)  # while the critic learnt
    assert model.num_timesteps >= 1024 and model.policy.log_std.requires_grad
    out = tmp_path / "fine"
    argv = ["--config", str(cfg_path), "--out", str(out), "--resume", str(SHIPPED_POLICY), "--no-progress"]
    assert train.main(argv) == 0
    tuned = load_policy(out / "policy.npz")
    assert tuned.layout == shipped.layout and not np.allclose(tuned.weights[0], shipped.weights[0])  # it trained on
    cost = json.loads((out / "eval.json").read_text())
    assert cost["steps"] >= 1024 + 512 and cost["steps_this_run"] == cost["steps"]  # the warm-up is in the cost
    assert tuned.log_std is not None  # exports keep the trained noise
    again, _ = train.from_policy_file(out / "policy.npz", venv, cold, tmp_path / "m2")
    np.testing.assert_allclose(again.policy.log_std.detach().numpy(), tuned.log_std, atol=1e-6)  # explores with it
    bare = save_policy(tmp_path / "bare.npz", replace(shipped, log_std=None))  # a file from before 2026-12-16
    again, _ = train.from_policy_file(bare, venv, cold, tmp_path / "m3")
    np.testing.assert_allclose(again.policy.log_std.detach().numpy(), cfg.ppo.log_std_init)  # the config's
    cfg_path.write_text(yaml.safe_dump({**cfg_dict, "env": TINY["env"]}))
    assert train.main(argv) == 2  # deck12 config, deckcrestt29 file
    pd_file = save_policy(tmp_path / "pd.npz", replace(shipped, horizontal="pd-v1"))
    with pytest.raises(train.ConfigError, match="pd.npz: its N and E are flown by pd-v1"):
        train.from_policy_file(pd_file, venv, cold, tmp_path / "m4")  # the config's network would fly them
    pd_cfg = replace(cold, env=replace(cold.env, horizontal="pd-v1"))
    model, vec = train.from_policy_file(SHIPPED_POLICY, venv, pd_cfg, tmp_path / "m5")
    assert train.export_policy(model, vec, pd_cfg, tmp_path / "pd_out.npz").horizontal == "pd-v1"
    assert load_policy(tmp_path / "pd_out.npz").horizontal == "pd-v1"
    for narrower in ([32, 64], [64]):  # wider layers widen the file; narrower or fewer cannot hold it
        cfg_path.write_text(yaml.safe_dump({**cfg_dict, "ppo": {**TINY["ppo"], "net_arch": narrower}}))
        with pytest.raises(train.ConfigError, match="default.npz: a tanh network .* none narrower"):
            train.run(train.load_train_config(cfg_path), tmp_path / "x", resume=SHIPPED_POLICY, progress_bar=False)


@pytest.mark.parametrize("net_arch", [[64, 64], [128, 96]])
def test_a_policy_file_widens_to_the_timed_layout_acting_as_before(tmp_path, net_arch):
    """A config whose layout extends the file's (deckhistcmdt27 over a deckhistcmd26 file:
    the shipped one's network cut to those inputs) widens the file: the same actions
    whatever the time input holds, and
    the time's normalisation measured over whole episodes (it spans seconds, not the
    first step's zero). Wider hidden layers than the file's ([128, 96] over its [64, 64])
    act as before too, and their new units are live (not zero weights) so they can learn."""
    from dataclasses import asdict, replace

    from companion.policy import SHIPPED_POLICY
    from training.env import make_vec_env

    full = load_policy(SHIPPED_POLICY)
    w0, *rest = full.weights
    shipped = replace(
        full,
        layout="deckhistcmd26-v1",
        descent="none",  # the shipped file's descent law reads the crest tracker this layout lacks
        weights=(w0[:, :26], *rest),
        obs_mean=full.obs_mean[:26],
        obs_var=full.obs_var[:26],
    )
    old_file = save_policy(tmp_path / "hist26.npz", shipped)
    cfg_path = tmp_path / "timed.yaml"
    ppo = {**TINY["ppo"], "net_arch": net_arch}
    timed = {**TINY["env"], "observation": "deckhistcmdt27-v1"}
    cfg_path.write_text(yaml.safe_dump({**TINY, "env": timed, "ppo": ppo}))
    cfg = train.load_train_config(cfg_path)
    cfg = replace(cfg, run=replace(cfg.run, critic_warmup_steps=0))
    venv = make_vec_env(16, **asdict(cfg.env))
    model, vec = train.from_policy_file(old_file, venv, cfg, tmp_path / "m")
    obs = np.random.default_rng(5).normal(scale=2.0, size=(500, 27)).astype(np.float32)
    obs[:, 26] = np.random.default_rng(6).uniform(0.0, 40.0, 500)
    sb3, _ = model.predict(vec.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(sb3, shipped.act(obs[:, :26]), atol=1e-5)
    np.testing.assert_array_equal(vec.obs_rms.mean[:26], shipped.obs_centre)  # its trim folded in
    assert vec.obs_rms.mean[26] > 2.0 and vec.obs_rms.var[26] > 4.0
    first, second = train._actor_linears(model)[:2]
    new_units = first.weight[64:].detach()
    assert first.weight.shape == (net_arch[0], 27) and float(new_units.abs().sum()) >= net_arch[0] - 64
    assert second.weight.shape == (net_arch[1], net_arch[0])


def test_training_is_seeded(trained, tmp_path):
    cfg_path, out = trained
    again = tmp_path / "again"
    train.main(["--config", str(cfg_path), "--out", str(again), "--no-progress"])
    a, b = load_policy(out / "policy.npz"), load_policy(again / "policy.npz")
    for wa, wb in zip(a.weights, b.weights, strict=True):
        np.testing.assert_array_equal(wa, wb)


def test_config_errors_name_the_key_and_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**TINY, "ppo": {**TINY["ppo"], "n_epoch": 3}}))
    assert train.main(["--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "n_epoch" in err
    bad.write_text(yaml.safe_dump({**TINY, "env": {"reward": {"k9": 1}}}))
    assert train.main(["--config", str(bad)]) == 2
    assert "k9" in capsys.readouterr().err
    bad.write_text(yaml.safe_dump({**TINY, "run": {"stages": [{"timesteps": 5, "reward": {"k_bad": 1}}]}}))
    assert train.main(["--config", str(bad)]) == 2
    assert "k_bad" in capsys.readouterr().err
    bad.write_text(yaml.safe_dump({**TINY, "run": {"stages": [{"timesteps": 5, "env": {"ship": "paper"}}]}}))
    assert train.main(["--config", str(bad)]) == 2
    assert "ship cannot change in a stage" in capsys.readouterr().err
    bad.write_text(yaml.safe_dump({**TINY, "run": {"stages": [{"timesteps": 5, "env": {"gust_m_s2": [1, 0]}}]}}))
    assert train.main(["--config", str(bad)]) == 2
    assert "gust_m_s2" in capsys.readouterr().err
    bad.write_text("env: [1, 2\n")
    assert train.main(["--config", str(bad)]) == 2
    assert "not valid YAML" in capsys.readouterr().err


def test_shipped_configs_load():
    from pathlib import Path

    from training.chain import is_chain_file, load_chain

    for path in Path("training/configs").glob("*.yaml"):
        if is_chain_file(path):
            load_chain(path)
        else:
            train.load_train_config(path)
    for path in Path("training/studies").glob("*.yaml"):
        study.load_study(path)


def test_policy_file_is_checked(trained, tmp_path):
    _, out = trained
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a zip file")
    with pytest.raises(PolicyFileError, match="corrupt.npz"):
        load_policy(corrupt)
    policy = load_policy(out / "policy.npz")
    from dataclasses import replace

    with pytest.raises(PolicyFileError, match="does not match layout paper9-v1"):
        replace(policy, layout="paper9-v1", path="x.npz")
    with np.load(out / "policy.npz") as z:
        data = dict(z)
    data["layout"] = np.array("paper99")
    np.savez(tmp_path / "layout.npz", **data)
    with pytest.raises(PolicyFileError, match="unknown observation layout"):
        load_policy(tmp_path / "layout.npz")
    data["layout"] = np.array("deck12-v1")
    data["accel_limit"] = np.array([3.0, 3.0, 3.0])
    np.savez(tmp_path / "limits.npz", **data)
    with pytest.raises(PolicyFileError, match="action limits"):
        load_policy(tmp_path / "limits.npz")
    path = save_policy(tmp_path / "copy.npz", policy)
    assert not list(tmp_path.glob("*.tmp")) and load_policy(path).layout == "deck12-v1"
    np.testing.assert_array_equal(load_policy(path).log_std, policy.log_std.astype(np.float32))
    for bad, why in ((np.zeros(2), "log_std has shape"), (np.array([0.0, np.nan, 0.0]), "non-finite")):
        data["accel_limit"], data["log_std"] = ACCEL_LIMIT_NED_M_S2, bad
        np.savez(tmp_path / "noise.npz", **data)
        with pytest.raises(PolicyFileError, match=why):
            load_policy(tmp_path / "noise.npz")
    assert policy.horizontal == "policy"  # trained flying all three axes, and the file says so
    assert load_policy(save_policy(tmp_path / "pd.npz", replace(policy, horizontal="pd-v1"))).horizontal == "pd-v1"
    data["log_std"] = policy.log_std
    del data["horizontal"]  # a file from before the key: the network flies every axis
    np.savez(tmp_path / "old.npz", **data)
    assert load_policy(tmp_path / "old.npz").horizontal == "policy"
    data["horizontal"] = np.array("lqr")
    np.savez(tmp_path / "lqr.npz", **data)
    with pytest.raises(PolicyFileError, match="lqr.npz: unknown horizontal law 'lqr'"):
        load_policy(tmp_path / "lqr.npz")


def test_vsqp_eval_json_plots_and_same_episodes(trained, tmp_path, capsys):
    _, out = trained
    results = {}
    for g in ("pid-rel", "pid-abs", f"ppo:{out / 'policy.npz'}"):
        js = tmp_path / f"{g.split(':')[0]}.json"
        assert (
            eval_cli.main(
                [
                    "--guidance",
                    g,
                    "--scenario",
                    "paper",
                    "--episodes",
                    "12",
                    "--seed",
                    "7",
                    "--json",
                    str(js),
                    "--plots",
                    str(tmp_path / g.split(":")[0]),
                ]
            )
            == 0
        )
        results[g] = json.loads(js.read_text())
    s = results["pid-rel"]
    assert {"guidance", "scenario", "episodes", "seed", "success_rate", "outcomes"} <= set(s)
    assert set(s["v_dz"]) == {"min", "max", "mean", "std", "median"}
    assert (tmp_path / "pid-rel" / "box.png").stat().st_size > 1000
    assert (tmp_path / "pid-rel" / "trajectories.png").stat().st_size > 1000


def test_vsqp_eval_bad_inputs(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,heave_m\n0,0\n0.2,oops\n")
    assert eval_cli.main(["--guidance", "pid-rel", "--scenario", f"csv:{bad}", "--episodes", "2"]) == 2
    assert "bad.csv:3" in capsys.readouterr().err
    assert eval_cli.main(["--guidance", "lqr", "--scenario", "paper", "--episodes", "2"]) == 2
    assert "unknown guidance" in capsys.readouterr().err
    assert eval_cli.main(["--guidance", "ppo:/nonexistent.npz", "--scenario", "paper", "--episodes", "2"]) == 2
    assert "nonexistent.npz" in capsys.readouterr().err


def test_study_runs_compares_and_resumes(tmp_path):
    cfg = tmp_path / "a.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    cfg2 = tmp_path / "b.yaml"
    cfg2.write_text(yaml.safe_dump({**TINY, "env": {**TINY["env"], "reward": {"combination": "R1"}}}))
    spec = tmp_path / "study.yaml"
    spec.write_text(
        yaml.safe_dump(
            {
                "name": "tiny",
                "configs": [str(cfg), str(cfg2)],
                "seeds": [0],
                "workers": 1,
                "eval": {"scenario": "paper", "episodes": 6, "seed": 5},
            }
        )
    )
    out = tmp_path / "out"
    assert study.main(["--study", str(spec), "--out", str(out)]) == 0
    table = (out / "table.md").read_text()
    assert "| a |" in table and "| b |" in table and (out / "box.png").exists()
    mtime = (out / "a_s0" / "policy.npz").stat().st_mtime
    assert study.main(["--study", str(spec), "--out", str(out)]) == 0  # resumes: nothing retrained
    assert (out / "a_s0" / "policy.npz").stat().st_mtime == mtime


def test_a_stage_changes_the_randomisation_and_the_evaluation_is_clean():
    cfg = train.train_config(
        {**TINY, "run": {**TINY["run"], "stages": [{"timesteps": 5, "env": {"obs_delay_s": [0.0, 0.1]}}]}}
    )
    assert cfg.env.obs_delay_s == (0.0, 0.0)
    staged = train.stage_env(cfg.env, cfg.run.stages[0])
    assert staged.obs_delay_s == (0.0, 0.1) and staged.reward == cfg.env.reward and staged.ship == cfg.env.ship
    assert staged.without_faults().obs_delay_s == (0.0, 0.0) and not staged.without_faults().disturbed


def test_a_warm_start_teaches_the_actor_the_laws_commands_and_counts_its_critic_steps(tmp_path):
    """run.warm_start: the fresh actor imitates pid-rel (its mean action close to the law's
    on states it did not train on), the critic then learns alone, and the run says so."""
    from companion.guidance import make_guidance
    from companion.observation import accel_to_action
    from companion.policy import load_policy
    from training.env import LandingCore, env_config

    run = {**TINY["run"], "warm_start": "pid-rel", "warm_start_steps": 4000, "warm_start_epochs": 40}
    run.update(critic_warmup_steps=512, total_timesteps=512, stages=[])
    cfg_path = tmp_path / "warm.yaml"
    cfg_path.write_text(yaml.safe_dump({**TINY, "run": run}))
    out = tmp_path / "run"
    assert train.main(["--config", str(cfg_path), "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "eval.json").read_text())
    warm = summary["warm_start"]
    assert warm["law"] == "pid-rel" and warm["env_steps"] == 4000 // 16 * 16
    assert warm["loss_last"] < warm["loss_first"] / 3
    assert summary["steps"] >= 512 + 512  # the critic's steps and PPO's
    # on new episodes the file acts as the law does
    core = LandingCore(32, env_config({"ship": "paper-train", "observation": "deck12-v1"}), seeds=range(500, 532))
    core.reset_envs(np.arange(32))
    law, policy = make_guidance("pid-rel", 32), load_policy(out / "policy.npz")
    errors, spread = [], []
    for _ in range(60):
        want = accel_to_action(law.accel(core.seen(), core.cfg.dt_s))
        got = policy.act(core.obs)
        errors.append(got - want)
        spread.append(want)
        core.step(want)
    errors, spread = np.concatenate(errors), np.concatenate(spread)
    assert np.mean(errors**2) < 0.2 * np.var(spread, axis=0).sum()


def test_a_warm_start_names_a_baseline_and_starts_fresh(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**TINY, "run": {**TINY["run"], "warm_start": "ppo"}}))
    assert train.main(["--config", str(bad), "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    assert "warm_start" in capsys.readouterr().err


def test_a_warm_start_with_resume_is_refused_before_anything_is_loaded(tmp_path, capsys):
    cfg = tmp_path / "warm.yaml"
    cfg.write_text(yaml.safe_dump({**TINY, "run": {**TINY["run"], "warm_start": "pid-rel"}}))
    args = ["--config", str(cfg), "--out", str(tmp_path / "r"), "--resume", str(tmp_path / "none.zip"), "--no-progress"]
    assert train.main(args) == 2
    assert "cannot resume" in capsys.readouterr().err


def _tiny_chain(root, evaluate_stages=False):
    """A chain of two tiny configs: a fresh run, then a fine-tune of its policy file."""
    first = {**TINY, "run": {**TINY["run"], "stages": []}}
    second = {**TINY, "run": {**TINY["run"], "total_timesteps": 512, "stages": [], "critic_warmup_steps": 512}}
    (root / "one.yaml").write_text(yaml.safe_dump(first))
    (root / "two.yaml").write_text(yaml.safe_dump(second))
    chain = root / "tiny.chain.yaml"
    chain.write_text(yaml.safe_dump({"chain": ["one.yaml", "two.yaml"], "evaluate_stages": evaluate_stages}))
    return chain


def test_a_chain_trains_its_stages_as_the_separate_commands_do(tmp_path, capsys):
    """One command for the stages of a recipe: each resumes from the policy file of the one
    before, so it gives the very file the separate commands give; only the last stage is
    evaluated; chain.json records the stages and the wall time; run again, the finished
    stages are kept and only a changed one trains."""
    chain = _tiny_chain(tmp_path)
    out = tmp_path / "chained"
    assert train.main(["--config", str(chain), "--out", str(out), "--no-progress"]) == 0
    a, b = tmp_path / "a", tmp_path / "b"
    assert train.main(["--config", str(tmp_path / "one.yaml"), "--out", str(a), "--no-progress"]) == 0
    argv = ["--config", str(tmp_path / "two.yaml"), "--out", str(b), "--resume", str(a / "policy.npz"), "--no-progress"]
    assert train.main(argv) == 0
    chained, separate = np.load(out / "policy.npz"), np.load(b / "policy.npz")
    assert sorted(chained.files) == sorted(separate.files)
    for name in chained.files:  # weights, biases, normalisation, log_std, config: the same file
        np.testing.assert_array_equal(chained[name], separate[name], err_msg=name)
    assert (out / "two" / "command.txt").read_text().split() == [
        "vsqp-train",
        "--config",
        str(tmp_path / "two.yaml"),
        "--out",
        str(out / "two"),
        "--resume",
        str(out / "one" / "policy.npz"),
    ]  # the single command that trains the stage so
    record = json.loads((out / "chain.json").read_text())
    assert [s["out"] for s in record["stages"]] == [str(out / "one"), str(out / "two")]
    assert record["stages"][1]["resume"] == str(out / "one" / "policy.npz")
    assert record["wall_s"] > sum(s["train_wall_s"] for s in record["stages"])
    assert record["steps"] == sum(s["steps_this_run"] for s in record["stages"]) >= 1024 + 512 + 512
    assert json.loads((out / "one" / "eval.json").read_text())["evaluations"] == []  # trained on, not shipped
    last = json.loads((out / "eval.json").read_text())
    assert last["evaluations"][0]["episodes"] == 4 and last == json.loads((out / "two" / "eval.json").read_text())
    capsys.readouterr()
    before = (out / "two" / "policy.npz").stat().st_mtime_ns
    assert train.main(["--config", str(chain), "--out", str(out), "--no-progress"]) == 0
    said = capsys.readouterr().out
    assert said.count("finished before") == 2 and "2 stage(s) kept" in said
    assert (out / "two" / "policy.npz").stat().st_mtime_ns == before
    two = yaml.safe_load((tmp_path / "two.yaml").read_text())
    two["run"]["seed"] = 4
    (tmp_path / "two.yaml").write_text(yaml.safe_dump(two))
    assert train.main(["--config", str(chain), "--out", str(out), "--no-progress"]) == 0
    said = capsys.readouterr().out
    assert said.count("finished before") == 1 and "1 stage(s) kept" in said
    assert json.loads((out / "chain.json").read_text())["stages"][1]["kept"] is False


def test_a_chain_stopped_midway_goes_on_where_it_stopped(tmp_path, monkeypatch, capsys):
    """A chain cut short in its second stage: rerun, the first is kept and the second
    trains; meanwhile no product of an earlier chain is left looking like this one's. A
    stage folder trained or trimmed into since its chain is not kept."""
    from dataclasses import replace

    chain = _tiny_chain(tmp_path)
    out = tmp_path / "chained"
    argv = ["--config", str(chain), "--out", str(out), "--no-progress"]
    assert train.main(argv) == 0
    two = yaml.safe_load((tmp_path / "two.yaml").read_text())
    two["run"]["seed"] = 5  # the second stage changed, then the rerun cut short in it
    (tmp_path / "two.yaml").write_text(yaml.safe_dump(two))
    real_run = train.run

    def cut_short(cfg, stage_out, **kw):
        (stage_out / "policy.npz").write_bytes(b"half")
        raise KeyboardInterrupt

    monkeypatch.setattr(train, "run", cut_short)
    with pytest.raises(KeyboardInterrupt):
        train.main(argv)
    assert not (out / "policy.npz").exists() and not (out / "eval.json").exists()
    assert json.loads((out / "chain.json").read_text())["wall_s"] is None
    monkeypatch.setattr(train, "run", real_run)
    capsys.readouterr()
    assert train.main(argv) == 0
    said = capsys.readouterr().out
    assert "one.yaml finished before" in said and "two.yaml -> " in said
    assert load_policy(out / "policy.npz").config_digest == train.load_train_config(tmp_path / "two.yaml").digest()
    policy = load_policy(out / "two" / "policy.npz")
    save_policy(out / "two" / "policy.npz", replace(policy, trim_rel_pos_m=(0.01, 0.0)))
    capsys.readouterr()
    assert train.main(argv) == 0  # retrimmed by hand since: trained again
    assert capsys.readouterr().out.count("finished before") == 1


def test_a_chain_can_evaluate_every_stage(tmp_path):
    chain = _tiny_chain(tmp_path, evaluate_stages=True)
    out = tmp_path / "chained"
    assert train.main(["--config", str(chain), "--out", str(out), "--no-progress"]) == 0
    for stage in ("one", "two"):
        assert json.loads((out / stage / "eval.json").read_text())["evaluations"][0]["episodes"] == 4


def test_a_bad_chain_is_refused_before_anything_trains(tmp_path, capsys):
    chain = _tiny_chain(tmp_path)
    out = tmp_path / "r"

    def refused(data, *extra):
        chain.write_text(yaml.safe_dump(data))
        assert train.main(["--config", str(chain), "--out", str(out), "--no-progress", *extra]) == 2
        return capsys.readouterr().err

    good = {"chain": ["one.yaml", "two.yaml"]}
    assert "unknown key(s): stages" in refused({**good, "stages": 2})
    assert "gone.yaml: no such file" in refused({"chain": ["one.yaml", "gone.yaml"]})
    assert "non-empty list" in refused({"chain": []})
    assert "evaluate_stages: expected true or false" in refused({**good, "evaluate_stages": "yes"})
    assert "own config name" in refused({"chain": ["one.yaml", "one.yaml"]})
    assert "--resume applies to one config" in refused(good, "--resume", str(tmp_path / "x.npz"))
    two = yaml.safe_load((tmp_path / "two.yaml").read_text())
    (tmp_path / "two.yaml").write_text(yaml.safe_dump({**two, "env": {**two["env"], "reward": {"k9": 1}}}))
    err = refused(good)
    assert "two.yaml" in err and "k9" in err
    (tmp_path / "two.yaml").write_text(yaml.safe_dump({**two, "run": {**two["run"], "warm_start": "pid-rel"}}))
    assert "two.yaml: run.warm_start starts a fresh actor" in refused(good)
    assert not out.exists()  # nothing trained, nothing written


def test_the_shipped_chain_is_the_recipe_of_the_shipped_policy():
    from companion.policy import SHIPPED_POLICY
    from training.chain import load_chain

    chain = load_chain("training/configs/shipped.chain.yaml")
    assert [p.name for p, _ in chain.stages] == ["crest.yaml", "crest_tune.yaml", "crest_contact.yaml"]
    assert chain.stages[-1][1].env.observation == load_policy(SHIPPED_POLICY).layout
    # the export has no descent law; make train gives it the shipped file's after the chain
    recipe = [line.strip() for line in open("Makefile") if "shipped" in line and "$(PY)" in line]
    assert any("training.descent --policy runs/shipped/policy.npz" in line for line in recipe), recipe
    assert load_policy(SHIPPED_POLICY).descent == "calm-fast-v1+wave-dock-v5"
