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


def test_the_tables_name_every_parameter_of_the_types() -> None:
    # a field added to a ground or vegetation type is documented with it (the tables once
    # left out the visible meso-roughness, the parameter that gives a band its look)
    import dataclasses

    from arte.sim.terrain import GroundType, VegetationType

    tables = all_tables()
    for t, row in ((GroundType, "| ground type |"), (VegetationType, "| vegetation |")):
        header = next(line for line in tables.splitlines() if line.startswith(row))
        names = [c.strip() for c in header.strip("|").split("|")[1:]]
        assert names == [f.name for f in dataclasses.fields(t) if f.name != "name"]
