"""Shared fixtures: repository paths and the measured ship records (imported once)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHIP_DATA = REPO.parent / "shared" / "data" / "ship_motion"


@pytest.fixture(scope="session")
def usv_record_csv(tmp_path_factory) -> Path:
    """The USV heave record in the DESIGN.md CSV format, made by the importer."""
    from tools.import_ship_data import import_usv, write_record_csv

    if not SHIP_DATA.exists():
        pytest.skip(f"measured ship data not found at {SHIP_DATA}")
    out = tmp_path_factory.mktemp("ship") / "usv.csv"
    write_record_csv(out, import_usv(SHIP_DATA))
    return out
