"""The crest-hover study (tools/deck_wait_study.py): its laws, and a small run of it (the fit
itself: tests/test_crest_fit.py)."""

import numpy as np
import pytest

from companion.guidance import CrestHover
from tools import deck_wait_study as study
from vsqp_common.crest_fit import NOT_FITTED_RMS_M


def test_the_fit_law_is_the_teachers_hover_on_every_deck():
    """The study's fit law never rides: the teacher with no deck irregular enough."""
    law = study.fit_hover(3)
    rms = np.array([0.001, 0.5, NOT_FITTED_RMS_M])
    assert law.hovers(None, rms).all()
    assert not CrestHover(3).hovers(None, rms)[1]


def test_the_study_prints_a_row_per_law_and_scenario(capsys):
    assert study.main(["--episodes", "4", "--scenarios", "paper", "seastate:3"]) == 0
    rows = [line.split(" | ")[:2] for line in capsys.readouterr().out.splitlines()[2:]]
    assert rows == [["| oracle", "paper"], ["| fit", "paper"], ["| oracle", "seastate:3"], ["| fit", "seastate:3"]]


def test_an_unknown_law_is_refused():
    with pytest.raises(ValueError, match="unknown law"):
        study.evaluate("magic", "paper", 2, 0)
