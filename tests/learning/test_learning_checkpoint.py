from __future__ import annotations

import io

import pytest
import torch

from arte.core.errors import CheckpointError
from arte.learning import load_checkpoint, read_checkpoint, save_checkpoint
from arte.learning.checkpoint import FORMAT, FORMAT_VERSION
from tests.learning.helpers import batches, learner, same, snapshot


class NotATensor:
    """An arbitrary class: a checkpoint carrying it must be refused (weights_only)."""

    def __init__(self) -> None:
        self.payload = [1, 2, 3]


def _full_state(lrn) -> dict:
    st = lrn.state_dict()
    st.pop("torch_rng")
    return st


def _equal_states(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, dict):
            if not isinstance(y, dict) or not _equal_states(x, y):
                return False
        elif isinstance(x, torch.Tensor):
            if not (isinstance(y, torch.Tensor) and torch.equal(x, y)):
                return False
        elif x != y:
            return False
    return True


@pytest.mark.parametrize("method", ["ft", "er", "mir", "eru"])
def test_resume_is_bit_identical(method, tmp_path):
    data = batches(10, seed=4)
    straight = learner(method, seed=2)
    stats_straight = [straight.observe(x, y) for x, y in data]

    first = learner(method, seed=2)
    for x, y in data[:6]:
        first.observe(x, y)
    path = save_checkpoint(first, tmp_path / "ckpt.pt")
    del first
    resumed = learner(method, seed=77)  # different init and seed: everything must come back
    load_checkpoint(resumed, path)
    stats_resumed = [resumed.observe(x, y) for x, y in data[6:]]
    assert stats_resumed == stats_straight[6:]
    assert same(snapshot(resumed.model), snapshot(straight.model))
    assert torch.equal(resumed.memory.x, straight.memory.x)
    assert resumed.memory.n_seen == straight.memory.n_seen
    assert resumed.step_count == straight.step_count == 10


def _write(path, obj) -> None:
    buf = io.BytesIO()
    torch.save(obj, buf)
    path.write_bytes(buf.getvalue())


def _bad_files(tmp_path, good):
    raw = good.read_bytes()
    (tmp_path / "truncated.pt").write_bytes(raw[: len(raw) // 2])
    (tmp_path / "empty.pt").write_bytes(b"")
    (tmp_path / "text.pt").write_text("hello")
    _write(tmp_path / "not_ours.pt", {"weights": torch.zeros(3)})
    state = torch.load(good, weights_only=True)
    _write(tmp_path / "other_version.pt", {**state, "format_version": FORMAT_VERSION + 1})
    inner = {**state["state"], "version": 99}
    _write(tmp_path / "other_state_version.pt", {**state, "state": inner})
    _write(tmp_path / "pickled.pt", {"format": FORMAT, "format_version": 1, "state": NotATensor()})
    other = {**state["state"], "learner": "mir"}
    _write(tmp_path / "other_learner.pt", {**state, "state": other})
    cfg = {**state["state"], "config": {**state["state"]["config"], "lr": 0.5}}
    _write(tmp_path / "other_config.pt", {**state, "state": cfg})
    model = dict(state["state"]["model"])
    model["linear.weight"] = torch.zeros(2, 2)
    _write(tmp_path / "other_model.pt", {**state, "state": {**state["state"], "model": model}})
    mem = {**state["state"]["extra"]["memory"], "x": torch.zeros(1)}
    extra = {"memory": mem}
    _write(tmp_path / "bad_memory.pt", {**state, "state": {**state["state"], "extra": extra}})
    return [
        "truncated.pt",
        "empty.pt",
        "text.pt",
        "not_ours.pt",
        "other_version.pt",
        "other_state_version.pt",
        "pickled.pt",
        "other_learner.pt",
        "other_config.pt",
        "other_model.pt",
        "bad_memory.pt",
        "missing.pt",
    ]


def test_bad_checkpoints_raise_and_leave_the_learner_untouched(tmp_path):
    saved = learner("er", seed=5)
    for x, y in batches(3, seed=1):
        saved.observe(x, y)
    good = save_checkpoint(saved, tmp_path / "good.pt")

    running = learner("er", seed=6)
    for x, y in batches(4, seed=2):
        running.observe(x, y)
    names = _bad_files(tmp_path, good)
    for name in names:
        before = _full_state(running)
        with pytest.raises(CheckpointError) as info:
            load_checkpoint(running, tmp_path / name)
        assert name in str(info.value)
        assert _equal_states(before, _full_state(running)), name
    load_checkpoint(running, good)  # and a good one still loads
    assert same(snapshot(running.model), snapshot(saved.model))


def test_atomic_write_leaves_no_temporary_files(tmp_path):
    lrn = learner("ft")
    save_checkpoint(lrn, tmp_path / "a.pt")
    save_checkpoint(lrn, tmp_path / "a.pt")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.pt"]
    assert read_checkpoint(tmp_path / "a.pt")["learner"] == "ft"
