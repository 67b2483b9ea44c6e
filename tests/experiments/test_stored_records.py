"""Every record the studies have stored reads back through the records' codec and writes the same
JSON again (issue 32: the hand-written `to_json` / `from_json` of each record class became one
codec, `arte.sweep.records`, driven by the dataclass fields).

Walks results/ (the run records of Table II, the benchmark's drives, Table III, the terrain
stream, the ERU searches and the adaptation study; the evaluation's cases, the constraint-map
runs, the learnability rows (each holding a `ReferenceResult`), the place scores, and the
searches' scores and comparisons in their reports) and the sample sets' tour reports in
runs/cache; each kind is skipped where this checkout has none.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from arte.experiments.adaptation import AdaptRun
from arte.experiments.constraint_map.spec import RunResult
from arte.experiments.data.scoring import PlaceScore
from arte.experiments.eru_search.selection import Paired, Score
from arte.experiments.evaluate import CaseResult
from arte.experiments.learnability import LearnabilityRow
from arte.experiments.ocl.records import OclRun
from arte.experiments.table2.records import StoredRun
from arte.experiments.terrain_ocl.records import TerrainRun
from arte.runners.tour import TourReport
from arte.sweep.records import JsonObject, Record, to_json

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"
ENVELOPE = ("version", "key", "spec")

Found = Iterator[tuple[str, JsonObject]]


def _json(path: Path) -> JsonObject:
    doc: JsonObject = json.loads(path.read_text(encoding="utf-8"))
    return doc


def _runs(has: str) -> Found:
    """The run records under results/**/runs/ with the field `has`."""
    for p in sorted(RESULTS.glob("**/runs/*.json")):
        d = _json(p)
        if has in d:
            yield str(p.relative_to(ROOT)), d


def _entries(name: str, field: str) -> Found:
    """The entries of the list `field` of every report `name` under results/."""
    for p in sorted(RESULTS.glob(f"**/{name}")):
        for i, d in enumerate(_json(p).get(field, [])):
            yield f"{p.relative_to(ROOT)}#{field}[{i}]", d


def _table2() -> Found:
    yield from (r for r in _runs("trial") if "costmap" in r[1])
    yield from _entries("table2.json", "runs")


def _ocl() -> Found:
    yield from (r for r in _runs("device") if "accuracy_matrix" in r[1])
    yield from _entries("results.json", "runs")


def _terrain() -> Found:
    for where, d in [*_runs("tasks"), *_entries("terrain_ocl.json", "runs")]:
        yield where, {k: v for k, v in d.items() if k not in ENVELOPE}


def _cases() -> Found:
    for p in sorted(RESULTS.glob("**/cases/*.json")):
        yield str(p.relative_to(ROOT)), _json(p)
    yield from _entries("cases.json", "cases")


def _search(field: str) -> Callable[[], Found]:
    def found() -> Found:
        for p in sorted(RESULTS.glob("**/eru_search.json")):
            doc = _json(p)
            for phase in ("phase1", "phase2"):
                entries = doc.get(phase, {})
                assert isinstance(entries, dict)
                for i, d in enumerate(entries.get(field, [])):
                    yield f"{p.relative_to(ROOT)}#{phase}.{field}[{i}]", d

    return found


def _tours() -> Found:
    for p in sorted((ROOT / "runs" / "cache").glob("*.npz")):
        with np.load(p, allow_pickle=False) as z:
            if "tour" in z.files:
                yield str(p.relative_to(ROOT)), json.loads(str(z["tour"]))


KINDS: dict[str, tuple[type[Record] | type[CaseResult], Callable[[], Found]]] = {
    "table2": (StoredRun, _table2),
    "ocl": (OclRun, _ocl),
    "terrain": (TerrainRun, _terrain),
    "adaptation": (AdaptRun, lambda: (r for r in _runs("test_seed") if "rows" in r[1])),
    "evaluate": (CaseResult, _cases),
    "constraint_map": (RunResult, lambda: _entries("constraint_map.json", "runs")),
    "learnability": (LearnabilityRow, lambda: _entries("learnability.json", "rows")),
    "place_scores": (PlaceScore, lambda: _entries("scores.json", "scores")),
    "search_scores": (Score, _search("scores")),
    "search_comparisons": (Paired, _search("comparisons")),
    "tours": (TourReport, _tours),
}


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_stored_record_reads_back_and_writes_the_same_json(kind: str) -> None:
    cls, found = KINDS[kind]
    records = list(found())
    if not records:
        pytest.skip(f"no stored {cls.__name__} records in this checkout")
    for where, body in records:
        stored = to_json(body)  # as written: NaN literals of older records as null
        again = cls.from_json(body).to_json()
        # the store's envelope aside (an older record's `spec` lacks settings added since,
        # which its spec now writes at their defaults)
        assert _body(again) == _body(stored), where
        # and what it writes reads back to the same record
        assert cls.from_json(json.loads(json.dumps(again))).to_json() == again, where


def _body(doc: JsonObject) -> JsonObject:
    return {k: v for k, v in doc.items() if k not in ENVELOPE}
