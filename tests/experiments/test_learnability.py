"""The learnability report: it writes rows whose scores are NaN (None in its JSON)."""

from __future__ import annotations

import json
from pathlib import Path

from arte.experiments.learnability import LearnabilityRow, write_learnability
from arte.experiments.reference import ReferenceResult

NAN = float("nan")


def test_a_row_with_a_missing_score_is_written(tmp_path: Path) -> None:
    rows = [
        LearnabilityRow("env1", "online", ReferenceResult(0.5, NAN, 10, 5, 0.9), vs_reference=NAN),
        LearnabilityRow("env2", "offline->online", ReferenceResult(NAN, 0.25, 10, 5, 0.8), -0.125),
    ]
    md = write_learnability(rows, tmp_path, "arte sim learnability")
    text = md.read_text()
    assert "| env1 | online | 0.50 |  | 0.90 | 10 | 5 | nan x |" in text
    assert "| env2 | offline->online | nan | 0.25 | 0.80 | 10 | 5 | -0.12 |" in text
    doc = json.loads((tmp_path / "learnability.json").read_text())
    assert doc["rows"][0]["r2"] is None and doc["rows"][0]["vs_reference"] is None
    assert "shift" not in doc["rows"][0] and doc["rows"][1]["shift"] == -0.125
    back = [LearnabilityRow.from_json(r) for r in doc["rows"]]
    assert [r.to_json() for r in back] == doc["rows"]
