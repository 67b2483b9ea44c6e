"""The learnability report: it writes rows whose scores the records codec left as None (NaN)."""

from __future__ import annotations

import json
from pathlib import Path

from arte.experiments.learnability import write_learnability


def test_a_row_with_a_missing_score_is_written(tmp_path: Path) -> None:
    rows = [
        {"env": "env1", "condition": "online", "spearman": 0.5, "r2": None,
         "spearman_train": 0.9, "n_train": 10, "n_test": 5, "vs_reference": float("nan")},
        {"env": "env2", "condition": "offline->online", "spearman": None, "r2": 0.25,
         "spearman_train": 0.8, "n_train": 10, "n_test": 5, "shift": -0.125},
    ]  # fmt: skip
    md = write_learnability(rows, tmp_path, "arte sim learnability")
    text = md.read_text()
    assert "| env1 | online | 0.50 |  | 0.90 | 10 | 5 | nan x |" in text
    assert "| env2 | offline->online | nan | 0.25 | 0.80 | 10 | 5 | -0.12 |" in text
    doc = json.loads((tmp_path / "learnability.json").read_text())
    assert doc["rows"][0]["r2"] is None and doc["rows"][0]["vs_reference"] is None
