import math

import numpy as np
import pytest

from companion.guidance import Kinematics, PidAbs, PidRel, guidance_policy, make_descent, make_guidance
from companion.policy import SHIPPED_POLICY, load_policy
from tools import agreement
from training import demo
from training.evaluate import format_summary, run_episodes, scenario_config, summarise


def test_every_law_meets_the_same_episodes():
    cfg = scenario_config("paper")
    _, traj_rel = run_episodes("pid-rel", cfg, 20, seed=5, record_trajectories=True)
    _, traj_abs = run_episodes("pid-abs", cfg, 20, seed=5, record_trajectories=True)
    # same start: height above the pad at t = 0 identical for both laws
    np.testing.assert_array_equal(traj_rel["height_m"][0], traj_abs["height_m"][0])
    _, traj_other = run_episodes("pid-rel", cfg, 20, seed=6, record_trajectories=True)
    assert not np.array_equal(traj_rel["height_m"][0], traj_other["height_m"][0])


def test_run_is_reproducible_and_summary_has_design_layout():
    cfg = scenario_config("paper")
    a, _ = run_episodes("pid-rel", cfg, 30, seed=1)
    b, _ = run_episodes("pid-rel", cfg, 30, seed=1)
    assert a == b
    s = summarise(a, guidance="pid-rel", scenario="paper", seed=1)
    assert set(s) >= {
        "guidance",
        "scenario",
        "episodes",
        "seed",
        "success_rate",
        "outcomes",
        "v_dz",
        "v_rel_z",
        "d_xy",
        "ttc",
    }
    assert sum(s["outcomes"].values()) == 30
    assert set(s["v_dz"]) == {"min", "max", "mean", "std", "median"}
    touched = [i for i in a if i["outcome"] in ("landed", "crashed")]
    assert s["v_rel_z"]["max"] == pytest.approx(max(i["v_rel_z"] for i in touched))
    assert "success" in format_summary(s)


def test_summary_of_no_touchdown():
    s = summarise([{"outcome": "timeout", "v_dz": math.nan, "v_rel_z": math.nan, "d_xy": math.nan, "ttc": math.nan}])
    assert s["success_rate"] == 0.0 and s["v_dz"]["mean"] is None


def test_recorded_episodes_start_at_distinct_offsets(usv_record_csv):
    from training.env import LandingCore

    cfg = scenario_config(f"csv:{usv_record_csv}")
    infos, _ = run_episodes("pid-rel", cfg, 12, seed=0)
    assert len(infos) == 12
    core = LandingCore(12, cfg, seeds=range(12))
    core.reset_envs(np.arange(12), ship_uniforms=((np.arange(12) + 0.5) / 12)[:, None])
    assert len(np.unique(core.ship.t0_s)) == 12


@pytest.mark.parametrize("law", [PidRel, PidAbs])
def test_baselines_hold_limits_and_reset(law):
    n = 4
    g = law(n)
    rng = np.random.default_rng(0)
    k = Kinematics(*(rng.normal(scale=5, size=(n, 3)) for _ in range(6)))
    a = g.accel(k, 0.1)
    assert a.shape == (n, 3) and np.all(np.abs(a) <= [2.0, 2.0, 2.5])
    g.accel(k, 0.1)
    g.reset(np.array([1]))
    assert np.all(g._integral[1] == 0) and np.any(g._integral[0] != 0)


def test_baseline_names():
    assert make_guidance("pid-rel", 2).name == "pid-rel"
    with pytest.raises(ValueError, match="unknown guidance"):
        make_guidance("lqr", 2)


def test_the_crest_teacher_hovers_over_a_regular_deck_softer_than_its_first_version():
    """On the paper's deck the crest-hover law waits for the deck to come up: the vehicle's
    own speed at touchdown is a fraction of pid-rel's, and the v2 fit with its 3 cm margin
    lands softer and more often than v1's 1 cm under (on 40 episodes: 95 / 82.5 % and a mean
    v_dz of 0.042 / 0.074 m/s, pid-rel 0.405, when written)."""
    cfg = scenario_config("paper")
    runs = {g: summarise(run_episodes(g, cfg, 40, seed=0)[0]) for g in ("crest-hover", "crest-hover-v1", "pid-rel")}
    vdz = {g: s["v_dz"]["mean"] for g, s in runs.items()}
    assert vdz["crest-hover"] < 0.3 * vdz["pid-rel"]
    assert vdz["crest-hover"] < vdz["crest-hover-v1"]
    assert runs["crest-hover"]["success_rate"] > runs["crest-hover-v1"]["success_rate"]
    assert make_guidance("crest-hover-v1", 1).fit == "v1" and make_guidance("crest-hover", 1).fit == "v2"


def test_a_guidance_name_says_which_policy_file_it_flies():
    shipped = load_policy()
    assert guidance_policy("pid-rel") is None and guidance_policy("crest-hover") is None
    assert guidance_policy("ppo").config_digest == shipped.config_digest
    assert guidance_policy(f"ppo:{SHIPPED_POLICY}").config_digest == shipped.config_digest
    assert make_guidance("ppo", 1, policy=shipped).policy is shipped
    assert agreement.policy_digest("ppo") == shipped.identity and agreement.policy_digest("pid-abs") is None


def test_the_agreement_judges_a_sitl_landing_as_the_env_judges_an_episode():
    """At the first truth row over the deck and within the env's landing height (0.1 m) of
    the pad, not at the contact: a vehicle that comes down at 0.3 m/s relative and then
    creeps the last 0.1 m at 0.05 is judged at 0.3, as the env ends its episode there."""
    t = np.arange(0.0, 10.0, 0.01)
    falling = t < 3.015  # 0.1 m between the rows at 3.00 and 3.01 s, then creeping
    height = np.where(falling, 1.0015 - 0.3 * t, 0.0955 - 0.05 * (t - 3.015))
    closing = np.where(falling, 0.3, 0.05)
    pad_d = 0.2 * np.sin(t)  # a heaving pad: heights are taken over it
    pad_vel = 0.2 * np.cos(t)
    zero = np.zeros_like(t)
    truth = {"t_s": t, "pos_n": zero + 0.03, "pos_e": zero - 0.04, "pos_d": pad_d - height, "vel_n": zero}
    truth |= {"vel_e": zero, "vel_d": pad_vel + closing, "pad_pos_n": zero, "pad_pos_e": zero, "pad_pos_d": pad_d}
    truth |= {"pad_vel_n": zero, "pad_vel_e": zero, "pad_vel_d": pad_vel}
    at = agreement.at_landing_height(truth, start_s=0.5)
    assert at["outcome"] == "landed" and at["v_rel_z"] == pytest.approx(0.3)
    assert at["ttc"] == pytest.approx(2.51) and at["d_xy"] == pytest.approx(0.05)
    assert at["v_dz"] == pytest.approx(abs(pad_vel[301] + 0.3))
    off_deck = truth | {"pos_n": zero + 5.0}  # beside the deck: no touchdown, as in the env
    assert agreement.at_landing_height(off_deck, start_s=0.5) is None
    # the physical contact, from the SITL's report: its first touchdown, crashed if hard or not ours
    summary = {"outcome": "landed", "ttc": 12.0}
    td = {"impact_m_s": 0.2, "vel_d_m_s": 0.1, "offset_m": 0.1, "on_deck": True, "mode": "GUIDED"}
    assert agreement.at_contact({"touchdowns": [td]}, summary)["outcome"] == "landed"
    assert agreement.at_contact({"touchdowns": [td | {"impact_m_s": 0.6}]}, summary)["outcome"] == "crashed"
    assert agreement.at_contact({"touchdowns": [td | {"mode": "LAND"}]}, summary)["outcome"] == "crashed"
    assert agreement.at_contact({"touchdowns": []}, summary | {"outcome": "aborted"})["outcome"] == "aborted"


def test_demo_runs(capsys):
    demo.main(["--episodes", "5", "--record", "/nonexistent.csv"])
    out = capsys.readouterr().out
    assert "ppo on paper" in out and "pid-rel on paper" in out and "pid-abs on paper" in out and "v_dz" in out


def test_observation_sensitivity_variants_replace_only_their_part(tmp_path):
    from tools.obs_sensitivity import Observer, main

    cfg = scenario_config("paper")
    shown: dict[str, list] = {}

    def recording(variant):
        obs = Observer(variant)

        def observe(core):
            k = obs(core)
            shown.setdefault(variant, []).append((k, core.pad.acc_ned_m_s2.copy(), core.pad_seen().acc_ned_m_s2.copy()))
            return k

        return observe

    for variant in ("filter", "exact", "delay:1", "zero", "vdelay:1"):
        run_episodes("pid-rel", cfg, 3, seed=2, observe=recording(variant))
    k, exact, seen = shown["filter"][5]
    np.testing.assert_array_equal(k.pad_accel_ned_m_s2, seen)
    k, exact, _ = shown["exact"][5]
    np.testing.assert_array_equal(k.pad_accel_ned_m_s2, exact)
    np.testing.assert_array_equal(shown["delay:1"][5][0].pad_accel_ned_m_s2, shown["delay:1"][4][1])
    assert np.all(shown["zero"][5][0].pad_accel_ned_m_s2 == 0)
    # vdelay: the vehicle's acceleration one step old, the pad untouched
    assert not np.array_equal(
        shown["vdelay:1"][5][0].vehicle_accel_ned_m_s2, shown["filter"][5][0].vehicle_accel_ned_m_s2
    )
    with pytest.raises(ValueError, match="unknown variant"):
        Observer("bogus")
    assert main(["--episodes", "2", "--variants", "filter,bogus"]) == 2
    doc = tmp_path / "log.md"
    doc.write_text("# log\n")
    assert main(["--episodes", "2", "--variants", "filter,exact", "--doc", str(doc)]) == 0
    assert "| `exact` |" in doc.read_text() and "Reproduce: `python -m tools.obs_sensitivity" in doc.read_text()


def test_offline_faults_cells_and_table(tmp_path):
    from tools import offline_faults

    assert offline_faults.cell_settings("clean") == {}
    link = offline_faults.cell_settings("link:50,10")
    assert link["obs_delay_s"] == (0.05, 0.05) and link["action_delay_s"] == (0.05, 0.05)
    assert link["action_loss"] == pytest.approx((0.1, 0.1))
    assert offline_faults.cell_settings("gust:0.5") == {"gust_m_s2": (0.5, 0.5)}
    both = offline_faults.cell_settings("link:50,10+beacon:10")
    assert both["beacon_loss"] == pytest.approx((0.1, 0.1)) and both["obs_delay_s"] == (0.05, 0.05)
    with pytest.raises(ValueError, match="unknown cell"):
        offline_faults.cell_settings("link:50")
    with pytest.raises(ValueError, match="unknown cell"):
        offline_faults.cell_settings("link:50,10+beacon")
    doc = tmp_path / "log.md"
    doc.write_text("# log\n")
    args = ["--guidance", "pid-rel", "--episodes", "6", "--cells", "clean;link:100,0", "--doc", str(doc)]
    assert offline_faults.main(args) == 0
    text = doc.read_text()
    assert text.startswith("# log") and "| `link:100,0` | pid-rel |" in text and offline_faults.END in text
    assert offline_faults.main(["--cells", "windy"]) == 2


def test_offline_faults_one_direction_and_to_contact(capsys):
    from tools import offline_faults

    assert offline_faults.cell_settings("obs:50") == {"obs_delay_s": (0.05, 0.05)}
    assert offline_faults.cell_settings("act:100") == {"action_delay_s": (0.1, 0.1)}

    def mean_ttc(*extra):
        assert offline_faults.main(["--guidance", "pid-rel", "--episodes", "6", "--cells", "clean", *extra]) == 0
        out = capsys.readouterr().out
        return out, float(out.strip().splitlines()[-1].strip("|").split("|")[-1])

    paper_end, ttc_paper = mean_ttc()
    contact_end, ttc_contact = mean_ttc("--contact")
    assert "to contact" in contact_end and "to contact" not in paper_end
    assert ttc_contact > ttc_paper  # the same episodes, flown on from 0.1 m down to the deck


def test_offline_faults_as_the_sitl_flies(capsys):
    """--sitl flies Eq. 1's model at 100 Hz to contact: a 50 ms command delay then lands
    the same episodes differently from the step-averaged delay of --contact."""
    from tools import offline_faults

    assert offline_faults.SITL["physics_substeps"] == 10 and offline_faults.SITL["model_order"] == 6
    outs = []
    for flag in ("--contact", "--sitl"):
        args = ["--guidance", "pid-rel", "--episodes", "6", "--cells", "act:50", flag]
        assert offline_faults.main(args) == 0
        outs.append(capsys.readouterr().out)
    assert "as the SITL" in outs[1] and "as the SITL" not in outs[0]
    assert outs[0].splitlines()[-1] != outs[1].splitlines()[-1]


def eval_json(path, *extra) -> dict:
    """``vsqp-eval`` of the shipped policy on 40 paper episodes (seed 3) with ``extra``: its JSON."""
    import json

    from training import eval_cli

    argv = ["--guidance", "ppo", "--scenario", "paper", "--episodes", "40", "--seed", "3", "--json", str(path)]
    assert eval_cli.main([*argv, *extra]) == 0
    return json.loads(path.read_text())


def test_evaluation_judges_the_touchdown_at_contact_unless_told_the_step_end(tmp_path):

    from training import eval_cli
    from training.env import env_config
    from training.evaluate import EVAL_PHYSICS_SUBSTEPS

    assert scenario_config("paper").physics_substeps == EVAL_PHYSICS_SUBSTEPS
    assert scenario_config("paper", judge="step-end").physics_substeps == 1
    assert scenario_config("paper", env_config(physics_substeps=20)).physics_substeps == 20  # finer stays
    with pytest.raises(ValueError, match="unknown judge"):
        scenario_config("paper", judge="halfway")
    means = {}
    for judge in ("contact", "step-end"):
        s = eval_json(tmp_path / f"{judge}.json", "--judge", judge)
        assert s["judge"] == judge
        means[judge] = s["v_rel_z"]["mean"]
    # the step's end finds the vehicle after it went on into the deck: it reads impacts soft
    assert means["contact"] > means["step-end"] + 0.02, means
    with pytest.raises(SystemExit) as bad:
        eval_cli.main(["--guidance", "ppo", "--scenario", "paper", "--judge", "halfway"])
    assert bad.value.code == 2


def test_a_watching_dock_is_given_the_deck_before_the_descent_as_old_as_the_observation():
    """``watch_deck`` gives ``wave-dock-v3`` the pad's heave over the 20 s before the
    descent at the dock's 0.1 s, the newest one step before the descent, each as old as
    the slot's observations are (a link's delay); ``wave-dock-v2`` asks for none."""
    from companion.guidance import dock_of
    from training.env import LandingCore, env_config
    from training.evaluate import watch_deck

    cfg = scenario_config("paper", env_config({"obs_delay_s": (0.05, 0.05)}))
    for chain, wants in (("calm-fast-v1+wave-dock-v3", 200), ("calm-fast-v1+wave-dock-v2", 0)):
        law = make_guidance("ppo", 3)
        law.descent = make_descent(chain, 3)
        core = LandingCore(3, cfg, seeds=[7, 8, 9])
        index = np.arange(3)
        core.reset_envs(index)
        dock = dock_of(law.descent)
        dock.reset(index)
        watch_deck(dock, core, index, 60.0)  # at most what the dock asks for
        assert (dock.deck.count == wants).all()
        if wants:
            ago = 0.1 * np.arange(1, wants + 1) + 0.05  # newest first, as the memory holds it
            heave_mm = np.round(-core.ship.past_heave_m(ago, index) * 1000) / 1000  # the beacon's whole mm
            np.testing.assert_allclose(dock.deck.buf[:wants], heave_mm, atol=1e-9)


def test_vsqp_eval_watches_the_deck_before_the_descent_when_told(tmp_path, capsys):
    """``--watch-s 20``: the shipped dock (v3) judges the deck from the descent's start and
    lands these episodes sooner than without the watch; the JSON names the watch. A
    negative or non-finite watch is one line on stderr, status 2, no JSON."""

    from training import eval_cli

    ttc = {}
    for watch in ("0", "20"):
        s = eval_json(tmp_path / f"w{watch}.json", "--watch-s", watch)
        assert s.get("watch_s", 0.0) == float(watch)
        ttc[watch] = s["ttc"]["mean"]
    assert ttc["20"] < ttc["0"] - 1.0, ttc
    capsys.readouterr()
    for bad in ("-1", "nan", "61"):
        js = tmp_path / "bad.json"
        argv = ["--guidance", "ppo", "--scenario", "paper", "--episodes", "2", "--json", str(js), "--watch-s", bad]
        assert eval_cli.main(argv) == 2
        assert "--watch-s" in capsys.readouterr().err and not js.exists()
