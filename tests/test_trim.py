"""The horizontal trim of a policy file (training.trim): what the network is shown, the
file's key, and the measurement that puts the touchdowns on the pad centre."""

import json
from dataclasses import replace

import numpy as np
import pytest
import yaml

from companion.policy import NO_TRIM, SHIPPED_POLICY, PolicyFileError, load_policy, save_policy
from training import train, trim

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def untrimmed():
    return replace(load_policy(SHIPPED_POLICY), trim_rel_pos_m=NO_TRIM, descent="none")


def test_a_trim_is_added_to_the_relative_position_the_network_sees(untrimmed, tmp_path):
    obs = np.random.default_rng(7).normal(size=(300, untrimmed.obs_size))
    trimmed = replace(untrimmed, trim_rel_pos_m=(0.04, -0.05))
    shifted = obs.copy()
    shifted[:, :2] += [0.04, -0.05]
    np.testing.assert_allclose(trimmed.act(obs), untrimmed.act(shifted), atol=1e-12)
    assert not np.allclose(trimmed.act(obs), untrimmed.act(obs))
    again = load_policy(save_policy(tmp_path / "t.npz", trimmed))
    assert again.trim_rel_pos_m == (0.04, -0.05)
    np.testing.assert_allclose(again.act(obs), trimmed.act(obs), atol=1e-12)
    with np.load(save_policy(tmp_path / "u.npz", untrimmed)) as z:
        assert "trim_rel_pos_m" not in z.files  # a file without a trim is the file format before it
    assert load_policy(tmp_path / "u.npz").trim_rel_pos_m == NO_TRIM
    assert untrimmed.identity == untrimmed.config_digest != trimmed.identity  # an agreement says which flew


@pytest.mark.parametrize(
    "bad", [np.array([np.nan, 0.0]), np.array([0.6, 0.0]), np.array([0.0, 0.0, 0.0]), np.array(0.01)]
)
def test_a_trim_that_is_not_two_small_finite_values_is_refused(untrimmed, tmp_path, bad):
    path = save_policy(tmp_path / "p.npz", replace(untrimmed, trim_rel_pos_m=(0.01, 0.02)))
    with np.load(path) as z:
        data = dict(z)
    data["trim_rel_pos_m"] = bad
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(PolicyFileError, match="bad.npz: trim_rel_pos_m"):
        load_policy(tmp_path / "bad.npz")


@pytest.mark.slow
def test_the_trim_puts_the_touchdowns_on_the_pad_centre(untrimmed):
    """The shipped network settles 4-5 cm south and 2-6 cm east of the pad; trimmed, the
    median touchdown is within a centimetre of the centre on a ship it trained on."""
    ships = ["seastate:3"]
    t, rows = trim.measure_trim(untrimmed, episodes=60, ships=ships)
    assert np.hypot(*t) > 0.03 and rows[0].touchdowns == 60
    after, _ = trim.ship_rows(replace(untrimmed, trim_rel_pos_m=t), ships, 60, trim.TRIM_SEED)
    assert np.hypot(*after[0].median_ne_m) < 0.01
    assert after[0].mean_d_xy_m < 0.5 * rows[0].mean_d_xy_m
    assert trim.training_ships(untrimmed)[0] == "paper-train"  # from the file's own config


def test_the_trim_command_writes_the_file_or_names_the_problem(untrimmed, tmp_path, capsys):
    src = save_policy(tmp_path / "in.npz", untrimmed)
    out = tmp_path / "out.npz"
    argv = ["--policy", str(src), "--out", str(out), "--episodes", "8", "--ships", "seastate:3"]
    assert trim.main(argv) == 0
    printed = capsys.readouterr().out
    assert "untrimmed:" in printed and "trimmed by N" in printed
    assert load_policy(out).trim_rel_pos_m != NO_TRIM and load_policy(src).trim_rel_pos_m == NO_TRIM
    pd = save_policy(tmp_path / "pd.npz", replace(untrimmed, horizontal="pd-v1"))
    assert trim.main(["--policy", str(pd), "--episodes", "1"]) == 2  # its PD flies N and E: nothing to trim
    assert "pd.npz: its N and E are flown by pd-v1" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_bytes(b"junk")
    assert trim.main(["--policy", str(tmp_path / "junk.npz")]) == 2
    assert "junk.npz" in capsys.readouterr().err


def test_vsqp_train_trims_its_export_and_a_fine_tune_starts_from_the_trim(untrimmed, tmp_path):
    from training.env import make_vec_env

    cfg = {
        "env": {"ship": ["seastate:3"], "observation": untrimmed.layout},
        "ppo": {"n_envs": 16, "n_steps": 32, "batch_size": 256, "n_epochs": 1},
        "run": {"total_timesteps": 512, "critic_warmup_steps": 0, "eval_episodes": 4, "trim_episodes": 8},
    }
    cfg_path = tmp_path / "trim.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg))
    src = save_policy(tmp_path / "src.npz", replace(untrimmed, trim_rel_pos_m=(0.03, -0.02)))
    out = tmp_path / "run"
    assert train.main(["--config", str(cfg_path), "--out", str(out), "--resume", str(src), "--no-progress"]) == 0
    summary = json.loads((out / "eval.json").read_text())
    exported = load_policy(out / "policy.npz")
    assert summary["trim_rel_pos_m"] is not None and exported.trim_rel_pos_m == tuple(summary["trim_rel_pos_m"])
    loaded = train.load_train_config(cfg_path)
    venv = make_vec_env(16, **{**loaded.env.__dict__})
    trimmed = load_policy(src)
    model, vec = train.from_policy_file(src, venv, loaded, tmp_path / "m")
    obs = np.random.default_rng(5).normal(scale=2.0, size=(200, trimmed.obs_size)).astype(np.float32)
    sb3, _ = model.predict(vec.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(sb3, trimmed.act(obs), atol=1e-5)  # the trim folded into the normalisation
    cfg["run"]["trim_episodes"] = -1
    cfg_path.write_text(yaml.safe_dump(cfg))
    assert train.main(["--config", str(cfg_path), "--out", str(tmp_path / "x"), "--no-progress"]) == 2
