"""The report writer carries over, marked, what only a retraining could measure again."""

from pathlib import Path

from tools.make_results import baseline_gains, carried, previous_sections


def test_sections_of_the_previous_report_are_carried_over_marked(tmp_path):
    old = tmp_path / "results.md"
    old.write_text("# Results\n\nintro\n\n## Training cost\n\n46M steps in 1988 s.\n\n## Study `rewards`\n\n| a |\n")
    sections = previous_sections(old)
    assert list(sections) == ["Training cost", "Study `rewards`"]
    assert "46M steps in 1988 s." in sections["Training cost"]
    lines = carried("Training cost", sections["Training cost"], "runs/default is not here")
    assert lines[1] == "## Training cost"
    assert "Carried over" in lines[3] and "runs/default is not here" in lines[3]
    assert lines[-1] == "46M steps in 1988 s."  # trailing blank lines dropped
    assert previous_sections(tmp_path / "missing.md") == {}
    old.write_text("\n".join(["# Results", *carried("Training cost", sections["Training cost"], "x")]) + "\n")
    again = carried("Training cost", previous_sections(old)["Training cost"], "x")
    assert again == carried("Training cost", sections["Training cost"], "x")  # carried twice, marked once


def test_the_report_lists_the_baselines_gains_as_shipped():
    from companion.guidance import PidRel

    text = "\n".join(baseline_gains())
    assert f"`kp_vz_1_s` {PidRel.kp_vz_1_s}" in text and "`pid-abs`" in text


def test_training_cost_comes_from_the_run_folders_or_else_their_record(tmp_path):
    import json

    from tools.make_results import training_stages

    record = tmp_path / "training_cost.json"
    old = {"run": "runs/old", "steps": 100, "wall_s": 10.0, "command": "`vsqp-train --out runs/old`"}
    record.write_text(json.dumps([old]))
    new = tmp_path / "new"
    new.mkdir()
    (new / "eval.json").write_text(json.dumps({"steps_this_run": 50, "wall_s": 5.0}))
    (new / "command.txt").write_text(f"vsqp-train --resume runs/old/model.zip --out {new}\n")
    stages = training_stages([tmp_path / "runs/old", new], record)
    assert stages == []  # runs/old is recorded under its own name, not this one
    stages = training_stages([Path("runs/old"), new], record)
    assert [(s["steps"], s["from_record"]) for s in stages] == [(100, True), (50, False)]
    assert "--resume runs/old/model.zip" in stages[1]["command"]
    written = json.loads(record.read_text())  # the folder's figures join the record
    assert [r["run"] for r in written] == ["runs/old", str(new)] and "from_record" not in written[1]


def test_a_success_rate_comes_with_its_wilson_interval():
    from tools.make_results import success_interval, table, target_table

    def summary(landed, n):
        stats = {"min": 0.1, "max": 0.2, "mean": 0.15, "std": 0.01, "median": 0.15}
        outcomes = {"landed": landed, "crashed": n - landed}
        return {"episodes": n, "outcomes": outcomes, "success_rate": landed / n if n else 0.0} | {
            k: stats for k in ("v_dz", "v_rel_z", "d_xy", "ttc")
        }

    assert success_interval(summary(197, 200)) == "95.7-99.5 %"  # 98.5 %: 99 % inside it
    assert success_interval(summary(174, 200)) == "81.6-91.0 %"
    assert success_interval(summary(200, 200)) == "98.1-100.0 %"
    assert success_interval(summary(0, 0)) == "-"
    assert "| ppo | 98.5 % | 95.7-99.5 % | landed 197, crashed 3 |" in table({"ppo": summary(197, 200)})
    rows = target_table({"paper": {"ppo": summary(197, 200), "pid-rel": summary(150, 200)}})
    assert "| `paper` | success >= 99 % | 98.5 % (95.7-99.5 %) | **missed** |" in rows
    from tools.make_results import WATCHED

    both = target_table({"paper": {"ppo": summary(197, 200), WATCHED: summary(199, 200), "pid-rel": summary(100, 200)}})
    assert f"| `paper` | {WATCHED}: success >= 99 % | 99.5 % (97.2-99.9 %) | met |" in both
    assert "| `paper` | success >= 99 % | 98.5 % (95.7-99.5 %) | **missed** |" in both


def test_the_policy_line_names_the_dock_and_its_rules():
    from companion.docking import WaveDock, WaveDockV2, WaveDockV3, WaveDockV4
    from tools.make_results import describe_law

    v1, v2 = describe_law(WaveDock(1)), describe_law(WaveDockV2(1))
    assert "`companion.docking.WaveDock`" in v1 and "2 s within 0.04 m" in v1 and "4 s" not in v1
    assert "`companion.docking.WaveDockV2`" in v2 and "2 s within 0.05 m rms and 4 s within 0.12 m" in v2
    assert "at least 0.1 m" in v2 and "under 1 m/s^2" in v2 and "seen before" not in v2
    v3 = describe_law(WaveDockV3(1))
    assert "within 1.5 m of touchdown" in v3 and "the 20 s of deck seen before the descent" in v3
    assert "still rises" not in v3 and "still rises" in describe_law(WaveDockV4(1))
