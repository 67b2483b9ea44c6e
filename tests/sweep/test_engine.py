from __future__ import annotations

import json
import os
import sys
import tempfile
from dataclasses import dataclass
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arte.core.errors import ConfigError
from arte.sweep import (
    IncompleteRecord,
    NewerRecordError,
    ResultStore,
    Spec,
    Standing,
    SweepError,
    run_study,
    run_sweep,
)
from tests.conftest import require_or_skip


@dataclass(frozen=True)
class Toy:
    """A spec: `n` and `tag` decide the result, `where` does not."""

    n: int
    tag: str = "a"
    where: str = "here"

    def key(self) -> str:
        return f"toy-{self.n}"

    def identity(self) -> dict[str, Any]:
        return {"n": self.n, "tag": self.tag, "shape": (self.n, 2)}


def square(spec: Toy) -> dict[str, Any]:
    if spec.tag == "boom" and spec.n == 2:
        raise RuntimeError(f"run {spec.n} blew up")
    return {"value": spec.n**2, "tag": spec.tag, "pid": os.getpid()}


class Counting:
    def __init__(self, fail_on: int | None = None, exc: type[BaseException] = RuntimeError):
        self.calls: list[str] = []
        self.fail_on = fail_on
        self.exc = exc

    def __call__(self, spec: Toy) -> dict[str, Any]:
        self.calls.append(spec.key())
        if spec.n == self.fail_on:
            raise self.exc(f"run {spec.n} failed")
        return square(spec)


def _sweep(specs, fn, store, **kw):
    messages: list[str] = []
    res = run_sweep(specs, fn, store, progress=False, report=messages.append, **kw)
    return res, messages


def test_a_dataclass_with_key_and_identity_is_a_spec():
    assert isinstance(Toy(1), Spec)


def test_resume_runs_only_what_is_not_stored(tmp_path):
    store = ResultStore(tmp_path / "runs")
    specs = [Toy(n) for n in range(4)]
    fn = Counting()
    res, msgs = _sweep(specs, fn, store)
    assert fn.calls == ["toy-0", "toy-1", "toy-2", "toy-3"] and not msgs
    assert list(res) == [s.key() for s in specs] and res["toy-3"]["value"] == 9
    stored = json.loads(store.path("toy-3").read_text())
    assert list(stored)[:3] == ["version", "key", "spec"] and stored == res["toy-3"]
    assert stored["spec"] == {"n": 3, "tag": "a", "shape": [3, 2]}
    fn.calls.clear()
    again, msgs = _sweep(specs, fn, store)
    assert fn.calls == [] and again == res and not msgs
    store.path("toy-1").unlink()
    _sweep(specs, fn, store)
    assert fn.calls == ["toy-1"]
    # what does not enter the identity does not force a rerun
    fn.calls.clear()
    _sweep([Toy(n, where="there") for n in range(4)], fn, store)
    assert fn.calls == []
    assert not [p for p in (tmp_path / "runs").iterdir() if p.suffix != ".json"]  # no temps


def test_a_result_stored_for_another_identity_is_recomputed(tmp_path):
    store = ResultStore(tmp_path)
    _sweep([Toy(1, "a")], square, store)
    fn = Counting()
    res, msgs = _sweep([Toy(1, "b")], fn, store)
    assert fn.calls == ["toy-1"] and res["toy-1"]["tag"] == "b"
    assert len(msgs) == 1 and msgs[0].startswith("recomputing toy-1:")
    assert "'tag': 'a'" in msgs[0] and "'tag': 'b'" in msgs[0]
    assert store.load(Toy(1, "b")) == res["toy-1"] and store.load(Toy(1, "a")) is None


def test_a_partial_record_is_reported_as_completed_and_run_again(tmp_path):
    """A record whose `check` raises IncompleteRecord (sound, short of what the spec asks) is
    'partial': run again, reported as 'completing', never 'recomputing'."""

    def check(spec: Toy, record: dict[str, Any]) -> None:
        if record["value"] == 1:
            raise IncompleteRecord("lacks the value of run 2")

    store = ResultStore(tmp_path, check=check)
    ResultStore(tmp_path).save(Toy(1), square(Toy(1)))
    found = store.lookup(Toy(1))
    assert found.status == "partial" and found.result is None
    assert found.reason == f"{store.path('toy-1')}: lacks the value of run 2"
    fn = Counting()
    _, msgs = _sweep([Toy(1)], fn, store)
    assert fn.calls == ["toy-1"]
    assert msgs == [f"completing toy-1: {store.path('toy-1')}: lacks the value of run 2"]


@pytest.mark.parametrize(
    "content",
    ['{"version": 1, "key": "toy-1", "sp', "", "[1, 2]", "\xff\xfe", "version-0", "other-key"],
)
def test_a_corrupt_or_foreign_file_is_reported_and_recomputed(tmp_path, content):
    store = ResultStore(tmp_path, version=1)
    (good,) = _sweep([Toy(1)], square, store)[0].values()
    path = store.path("toy-1")
    if content == "version-0":  # an older code's record: replaced
        path.write_text(json.dumps({**good, "version": 0}))
    elif content == "other-key":
        path.write_text(json.dumps({**good, "key": "toy-9"}))
    else:
        path.write_bytes(content.encode("latin-1"))
    assert store.lookup(Toy(1)).status == "corrupt"
    fn = Counting()
    res, msgs = _sweep([Toy(1)], fn, store)
    assert fn.calls == ["toy-1"] and len(msgs) == 1 and str(path) in msgs[0]
    assert res == {"toy-1": {**good, "pid": os.getpid()}}
    assert store.lookup(Toy(1)).status == "ok"


def test_a_failed_run_is_reported_the_others_stored_and_retried_next_time(tmp_path):
    store = ResultStore(tmp_path)
    specs = [Toy(n) for n in range(4)]
    fn = Counting(fail_on=2)
    seen: list[str] = []
    with pytest.raises(SweepError) as err:
        run_sweep(
            specs,
            fn,
            store,
            progress=False,
            on_result=lambda s, r: seen.append(s.key()),
            report=lambda m: seen.append("msg: " + m.splitlines()[0]),
        )
    assert fn.calls == ["toy-0", "toy-1", "toy-2", "toy-3"]  # the sweep went on
    assert list(err.value.failures) == ["toy-2"] and "run 2 failed" in str(err.value)
    assert seen == ["toy-0", "toy-1", "msg: run toy-2 failed:", "toy-3"]
    assert sorted(store.finished(specs)) == ["toy-0", "toy-1", "toy-3"]
    retry = Counting()
    res, _ = _sweep(specs, retry, store)
    assert retry.calls == ["toy-2"] and len(res) == 4


def test_an_interrupted_sweep_keeps_every_result_that_arrived(tmp_path):
    store = ResultStore(tmp_path)
    specs = [Toy(n) for n in range(4)]
    fn = Counting(fail_on=2, exc=KeyboardInterrupt)
    with pytest.raises(KeyboardInterrupt):
        _sweep(specs, fn, store)
    assert fn.calls == ["toy-0", "toy-1", "toy-2"]  # stopped at once
    assert sorted(store.finished(specs)) == ["toy-0", "toy-1"]
    resume = Counting()
    _sweep(specs, resume, store)
    assert resume.calls == ["toy-2", "toy-3"]


def test_bad_sweeps_are_refused_before_any_run(tmp_path):
    store = ResultStore(tmp_path)
    fn = Counting()
    with pytest.raises(ConfigError, match="share the key"):
        _sweep([Toy(1), Toy(1, "b")], fn, store)

    @dataclass(frozen=True)
    class Unsafe(Toy):
        def key(self) -> str:
            return "../escape"

    with pytest.raises(ConfigError, match="not a safe file name"):
        _sweep([Unsafe(1)], fn, store)
    with pytest.raises(ConfigError, match="workers"):
        _sweep([Toy(1)], fn, store, workers=0)
    assert fn.calls == []
    with pytest.raises(ConfigError, match="'key'"):
        store.save(Toy(1), {"key": "toy-2", "value": 1})


def test_the_progress_bar_runs(tmp_path, capsys):
    res = run_sweep([Toy(n) for n in range(3)], square, ResultStore(tmp_path), progress=True)
    assert len(res) == 3


@pytest.mark.ray
@pytest.mark.xdist_group("ray")  # one local Ray cluster at a time
@pytest.mark.timeout(240)
def test_ray_local_cluster_runs_the_rest_and_reports_a_failure(tmp_path):
    try:
        import ray
        import ray.cloudpickle
    except ImportError:
        require_or_skip("ray is not installed (pip install -e '.[ocl]')")
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers need not import tests
    store = ResultStore(tmp_path)
    specs = [Toy(n, "boom") for n in range(4)]
    _sweep(specs[:1], square, store)  # toy-0 done here, before
    with pytest.raises(SweepError) as err:
        _sweep(specs, square, store, workers=2)
    assert list(err.value.failures) == ["toy-2"] and "blew up" in str(err.value)
    assert not ray.is_initialized()  # the cluster it started is shut down
    done = store.finished(specs)
    assert sorted(done) == ["toy-0", "toy-1", "toy-3"]
    assert done["toy-0"]["pid"] == os.getpid()  # not rerun
    assert {done["toy-1"]["pid"], done["toy-3"]["pid"]}.isdisjoint({os.getpid()})  # Ray workers
    assert done["toy-3"]["value"] == 9


# -- a newer version's record is never overwritten ---------------------------------------------


def test_a_newer_versions_record_is_kept_and_the_run_skipped(tmp_path):
    newer = ResultStore(tmp_path, version=3)
    _sweep([Toy(1), Toy(2)], square, newer)
    path = newer.path("toy-1")
    before = path.read_bytes()
    older = ResultStore(tmp_path, version=2)
    assert older.lookup(Toy(1)).status == "newer"
    fn = Counting()
    res, msgs = _sweep([Toy(1), Toy(2), Toy(3)], fn, older)
    assert fn.calls == ["toy-3"]  # the newer records are not recomputed
    assert path.read_bytes() == before  # nor overwritten
    assert json.loads(newer.path("toy-2").read_text())["version"] == 3
    assert list(res) == ["toy-3"]  # a newer format is not handed to this code
    skipped = [m for m in msgs if m.startswith("skipping")]
    assert len(skipped) == 2 and "toy-1" in skipped[0] and "newer" in skipped[0]
    assert "3" in skipped[0] and "kept" in skipped[0]
    with pytest.raises(NewerRecordError, match="toy-1"):
        older.save(Toy(1), {"value": 0})
    assert path.read_bytes() == before


def test_a_newer_record_written_during_the_run_is_kept(tmp_path):
    """Newer code sharing the folder stores the same key while this run computes."""
    older = ResultStore(tmp_path, version=1)
    newer = ResultStore(tmp_path, version=2)

    def racing(spec: Toy) -> dict[str, Any]:
        newer.save(spec, {"value": "from newer code"})
        return square(spec)

    res, msgs = _sweep([Toy(1)], racing, older)  # no SweepError: skipping is not failing
    assert res == {}
    assert json.loads(older.path("toy-1").read_text())["value"] == "from newer code"
    assert len(msgs) == 1 and msgs[0].startswith("skipping toy-1") and "newer" in msgs[0]


@pytest.mark.parametrize("version", ["2", True, None, [2], 1.5e308, "inf"])
def test_odd_version_fields_are_corrupt_not_newer(tmp_path, version):
    store = ResultStore(tmp_path, version=1)
    (good,) = _sweep([Toy(1)], square, store)[0].values()
    store.path("toy-1").write_text(json.dumps({**good, "version": version}))
    found = store.lookup(Toy(1))
    if version == 1.5e308:  # a number above 1 is a newer version, however large
        assert found.status == "newer"
    else:
        assert found.status == "corrupt" and "version" in found.reason


# -- lookup never raises on a file's content -----------------------------------------------------


@pytest.mark.parametrize("depth", [5_000, 200_000])
def test_a_deeply_nested_record_is_corrupt_not_a_recursion_error(tmp_path, depth):
    store = ResultStore(tmp_path)
    path = store.path("toy-1")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("[" * depth + "]" * depth)
    found = store.lookup(Toy(1))
    assert found.status == "corrupt" and str(path) in found.reason
    assert "nested" in found.reason
    fn = Counting()
    res, msgs = _sweep([Toy(1)], fn, store)  # reported, then recomputed
    assert fn.calls == ["toy-1"] and res["toy-1"]["value"] == 1
    assert len(msgs) == 1 and msgs[0].startswith("recomputing toy-1")


def test_a_deeply_nested_spec_inside_a_valid_envelope_is_reported_briefly(tmp_path):
    store = ResultStore(tmp_path)
    deep = "[" * 900 + "]" * 900  # loads, but must not be echoed whole
    store.path("toy-1").parent.mkdir(parents=True, exist_ok=True)
    store.path("toy-1").write_text(f'{{"version": 1, "key": "toy-1", "spec": {deep}}}')
    found = store.lookup(Toy(1))
    assert found.status == "stale" and len(found.reason) < 400


def test_a_folder_in_place_of_a_record_is_missing_and_its_run_fails_cleanly(tmp_path):
    store = ResultStore(tmp_path)
    store.path("toy-1").mkdir(parents=True)
    assert store.lookup(Toy(1)).status == "missing"
    with pytest.raises(SweepError) as err:
        _sweep([Toy(1), Toy(2)], square, store)
    assert list(err.value.failures) == ["toy-1"] and "cannot be stored" in str(err.value)
    assert store.lookup(Toy(2)).status == "ok"


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda kids: (
        st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=4)
    ),
    max_leaves=20,
)
_ENVELOPES = st.fixed_dictionaries(
    {},
    optional={
        "version": _JSON | st.integers(-3, 3),
        "key": _JSON | st.just("toy-1"),
        "spec": _JSON | st.just({"n": 1, "tag": "a", "shape": [1, 2]}),
        "value": _JSON,
    },
)


@settings(max_examples=150, deadline=None)
@given(
    content=st.binary(max_size=200)
    | _JSON.map(lambda v: json.dumps(v).encode())
    | _ENVELOPES.map(lambda v: json.dumps(v).encode())
    | st.integers(1, 3000).map(lambda d: b'{"a":' * d + b"1" + b"}" * d)
)
def test_lookup_never_raises_on_any_content(content):
    with tempfile.TemporaryDirectory() as tmp:
        store = ResultStore(tmp, version=1)
        store.path("toy-1").write_bytes(content)
        found = store.lookup(Toy(1))
        assert found.status in ("ok", "corrupt", "stale", "newer")
        assert (found.result is not None) == (found.status == "ok")
        if found.status != "ok":
            assert found.reason and str(store.path("toy-1")) in found.reason


# -- a result that cannot be stored is a failed run, not an abort --------------------------------


def test_a_result_that_cannot_be_stored_is_a_failed_run(tmp_path):
    store = ResultStore(tmp_path)
    nested: list[Any] = []
    cur = nested
    for _ in range(100_000):
        cur.append([])
        cur = cur[0]
    odd = {1: {"value": {1, 2}}, 2: "not a dict", 3: {"value": nested}}

    def fn(spec: Toy) -> Any:
        return odd.get(spec.n, square(spec))

    specs = [Toy(n) for n in range(5)]
    seen: list[str] = []
    with pytest.raises(SweepError) as err:
        run_sweep(
            specs, fn, store, progress=False,
            on_result=lambda s, r: seen.append(s.key()), report=seen.append,
        )  # fmt: skip
    assert sorted(err.value.failures) == ["toy-1", "toy-2", "toy-3"]
    text = str(err.value)
    assert "3 of 5 runs failed" in text and "cannot be stored" in text
    assert "not JSON-able" in err.value.failures["toy-1"]
    assert "returned str" in err.value.failures["toy-2"]
    assert [s for s in seen if not s.startswith("run ")] == ["toy-0", "toy-4"]  # the sweep went on
    assert sum(s.startswith("run toy-") and "failed" in s for s in seen) == 3
    assert sorted(store.finished(specs)) == ["toy-0", "toy-4"]
    assert not store.path("toy-1").exists() and not store.path("toy-3").exists()
    retry = Counting()
    res, _ = _sweep(specs, retry, store)  # retried next time, as any failed run
    assert retry.calls == ["toy-1", "toy-2", "toy-3"] and len(res) == 5


# ---- the Study protocol ----------------------------------------------------------------------
class ToyStudy:
    """A study of `Toy` specs whose report is the list of `Standing`s it was given."""

    def __init__(self, root: Any, refuse: str | None = None) -> None:
        self.root = root
        self.refuse = refuse
        self.reports: list[Standing] = []
        self.prepared: list[str] = []

    def prepare(self, specs: Any) -> None:
        self.prepared = [s.key() for s in specs]
        if self.refuse is not None:
            raise ConfigError(self.refuse)

    def store(self) -> ResultStore:
        return ResultStore(self.root / "runs")

    def run_fn(self) -> Any:
        return square

    def label(self, spec: Toy, record: dict[str, Any]) -> str:
        return f"{spec.key()}: {record['value']}"

    def write_report(self, standing: Standing) -> None:
        self.reports.append(standing)


def test_a_study_reports_before_any_run_after_each_and_with_its_failures(tmp_path):
    study = ToyStudy(tmp_path)
    specs = [Toy(1, "boom"), Toy(2, "boom"), Toy(3, "boom")]
    with pytest.raises(SweepError):
        run_study(study, specs, progress=False, report=lambda msg: None)
    first, *during, last = study.reports
    assert first.results == {} and first.not_run == ["toy-1", "toy-2", "toy-3"]
    assert [sorted(s.results) for s in during] == [["toy-1"], ["toy-1", "toy-3"]]
    assert sorted(last.results) == ["toy-1", "toy-3"] and list(last.failed) == ["toy-2"]
    assert last.missing_doc() == {
        "total_runs": 3,
        "finished_runs": 2,
        "failed": {"toy-2": last.failures["toy-2"]},
        "not_run": [],
    }
    assert last.missing_lines()[0] == "## Runs without a result"
    assert last.missing_lines()[2] == "- toy-2: failed: RuntimeError: run 2 blew up"
    # the next study resumes: only toy-2 (now another run, that does not fail) goes again, and
    # the first report says it is not run yet
    again = ToyStudy(tmp_path)
    res = run_study(again, [Toy(1, "boom"), Toy(2), Toy(3, "boom")], progress=False, report=print)
    assert again.reports[0].not_run == ["toy-2"]
    assert again.reports[0].missing_lines()[2] == "- toy-2: not run yet"
    assert len(again.reports) == 2 and sorted(res) == ["toy-1", "toy-2", "toy-3"]


def test_a_study_refuses_bad_workers_before_its_first_report(tmp_path):
    study = ToyStudy(tmp_path)
    with pytest.raises(ConfigError, match="workers"):
        run_study(study, [Toy(1)], workers=0, progress=False)
    assert study.reports == []


def test_a_study_that_prepare_refuses_runs_and_writes_nothing(tmp_path):
    study = ToyStudy(tmp_path, refuse="no data set for toy-2")
    with pytest.raises(ConfigError, match="no data set"):
        run_study(study, [Toy(1), Toy(2)], progress=False)
    assert study.prepared == ["toy-1", "toy-2"]
    assert study.reports == [] and not (tmp_path / "runs").exists()


def test_a_finished_study_returns_every_stored_result(tmp_path):
    study = ToyStudy(tmp_path)
    res = run_study(study, [Toy(1), Toy(2)], progress=False, report=lambda msg: None)
    assert {k: r["value"] for k, r in res.items()} == {"toy-1": 1, "toy-2": 4}
    assert study.reports[-1].missing_lines() == [] and study.reports[-1].failed == {}


# -- two sweeps on one store (issue 31) ---------------------------------------------------------


def slow_square(spec: Toy) -> dict[str, Any]:
    """`square`, slowly, logging each call to `$ARTE_TEST_LOG` (one append per call)."""
    with open(os.environ["ARTE_TEST_LOG"], "a") as log:
        log.write(f"{os.getpid()} {spec.key()}\n")
    import time

    time.sleep(0.3)
    return square(spec)


_TWIN = """
import json, sys, time
from pathlib import Path
from arte.sweep import ResultStore, run_sweep
from tests.sweep.test_engine import Toy, slow_square
root, go = Path(sys.argv[1]), Path(sys.argv[2])
while not go.exists():
    time.sleep(0.01)
res = run_sweep([Toy(n) for n in range(6)], slow_square, ResultStore(root), progress=False,
                report=lambda m: print(m, file=sys.stderr), poll_s=0.05)
print(json.dumps(sorted(res)))
"""


@pytest.mark.timeout(300)
def test_two_sweeps_on_one_store_compute_each_run_once(tmp_path):
    import subprocess

    root, go, log = tmp_path / "runs", tmp_path / "go", tmp_path / "calls.log"
    env = {**os.environ, "ARTE_TEST_LOG": str(log)}
    twins = [
        subprocess.Popen(
            [sys.executable, "-c", _TWIN, str(root), str(go)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
            cwd=os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
        )
        for _ in range(2)
    ]  # fmt: skip
    import time

    time.sleep(3.0)  # both imported and waiting
    go.write_text("")
    outs = [p.communicate(timeout=240) for p in twins]
    for p, (out, err) in zip(twins, outs, strict=True):
        assert p.returncode == 0, err
        assert json.loads(out) == [f"toy-{n}" for n in range(6)], err  # each has every result
    calls = [line.split()[1] for line in log.read_text().splitlines()]
    assert sorted(calls) == [f"toy-{n}" for n in range(6)]  # each run computed once
    assert not list(root.glob("*.lock"))  # every lock released and removed


@pytest.mark.parametrize("other_finishes", [True, False])
def test_a_run_locked_by_another_sweep_is_waited_for(tmp_path, other_finishes):
    store = ResultStore(tmp_path)
    specs = [Toy(n) for n in range(3)]
    other = store.lock("toy-1")  # another sweep holds toy-1 (a second open file: its own lock)
    assert not isinstance(other, str)
    messages: list[str] = []

    def report(msg: str) -> None:
        messages.append(msg)
        if "waiting" in msg:  # the other sweep ends: with its result, or without one
            if other_finishes:
                store.save(Toy(1), {**square(Toy(1)), "pid": -1})
            other.release()

    fn = Counting()
    res = run_sweep(specs, fn, store, progress=False, report=report, poll_s=0.01)
    assert sorted(res) == ["toy-0", "toy-1", "toy-2"]
    assert any("toy-1: another sweep runs it (pid" in m for m in messages), messages
    if other_finishes:
        assert fn.calls == ["toy-0", "toy-2"] and res["toy-1"]["pid"] == -1
        assert any("reusing toy-1" in m for m in messages)
    else:
        assert fn.calls == ["toy-0", "toy-2", "toy-1"] and res["toy-1"]["pid"] == os.getpid()


def test_a_lock_left_by_a_dead_sweep_does_not_block(tmp_path):
    store = ResultStore(tmp_path)
    tmp_path.mkdir(exist_ok=True)
    store.lock_path("toy-0").write_text(json.dumps({"pid": 2**22 + 7, "host": "gone"}))  # kill -9
    fn = Counting()
    res, msgs = _sweep([Toy(0)], fn, store)
    assert fn.calls == ["toy-0"] and res["toy-0"]["value"] == 0 and not msgs
    assert not store.lock_path("toy-0").exists()
