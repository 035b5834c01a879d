"""The report writer carries over, marked, what only a retraining could measure again."""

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


def test_the_report_lists_the_baselines_gains_as_shipped():
    from companion.guidance import PidRel

    text = "\n".join(baseline_gains())
    assert f"`kp_vz_1_s` {PidRel.kp_vz_1_s}" in text and "`pid-abs`" in text
