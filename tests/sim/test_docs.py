"""docs/sim.md documents every parameter of every environment: its tables equal the registry's."""

from __future__ import annotations

from pathlib import Path

import pytest

from arte.sim.describe import all_tables, config_table

DOC = Path(__file__).resolve().parents[2] / "docs" / "sim.md"


@pytest.mark.sim
def test_docs_tables_match_the_registry() -> None:
    text = DOC.read_text()
    assert all_tables() in text, "regenerate the tables of docs/sim.md from arte.sim.describe"
    assert config_table() in text
