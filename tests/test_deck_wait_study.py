"""The crest-hover study (tools/deck_wait_study.py): its fit, and a small run of it."""

import numpy as np
import pytest

from tools import deck_wait_study as study


@pytest.mark.parametrize("omega", [0.3, 0.8, 1.3])
def test_the_fit_finds_the_crest_of_a_two_harmonic_deck_under_a_drift(omega):
    """Two harmonics (the paper's model, second harmonic at 0.2 of the first) on a steady
    drift, 20 s at 10 Hz: the fitted crest is within 1 cm of the wave's highest point."""
    law = study.FitHover(1)
    t = -0.1 * np.arange(law.size)  # newest first
    phase, phase2 = 1.1, -0.4
    up = 0.8 * np.sin(omega * t + phase) + 0.16 * np.sin(2 * omega * t + phase2) + 0.02 * t
    theta = np.linspace(0.0, 2 * np.pi, 2000)
    crest = (0.8 * np.sin(theta + phase) + 0.16 * np.sin(2 * theta + phase2)).max()
    rise = law.rise_m(up[:, None])[0]
    assert up[0] + rise == pytest.approx(crest, abs=0.01)


def test_the_study_prints_a_row_per_law_and_scenario(capsys):
    assert study.main(["--episodes", "4", "--scenarios", "paper", "seastate:3"]) == 0
    rows = [line.split(" | ")[:2] for line in capsys.readouterr().out.splitlines()[2:]]
    assert rows == [["| oracle", "paper"], ["| fit", "paper"], ["| oracle", "seastate:3"], ["| fit", "seastate:3"]]


def test_an_unknown_law_is_refused():
    with pytest.raises(ValueError, match="unknown law"):
        study.evaluate("magic", "paper", 2, 0)
