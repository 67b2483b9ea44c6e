"""Strict checkpoints: everything validated before anything changes; corrupt files caught;
temporary files of killed saves cleaned."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from arte.core import CheckpointError, ConfigError
from arte.core.io import atomic_write_bytes
from arte.pipeline import Arte, ArteConfig, load_offline, save_offline, train_offline
from tests.pipeline.synthetic import BEFORE, TYPES, mixed


@pytest.fixture(scope="module")
def offline():  # type: ignore[no-untyped-def]
    return train_offline(
        mixed(list(TYPES), 20, BEFORE, np.random.default_rng(0)), ArteConfig(method="off")
    )


def _fed(method: str, offline) -> Arte:  # type: ignore[no-untyped-def]
    arte = Arte(ArteConfig(method=method), offline)
    rng = np.random.default_rng(1)
    for _ in range(4):
        arte.add_samples(mixed(["gravel", "rocks"], 5, BEFORE, rng))
        arte.process()
    return arte


def _snapshot(arte: Arte) -> dict[str, Any]:
    st = arte.state_dict()
    return {"model": {k: v.clone() for k, v in arte.model.state_dict().items()}, "bins": st["bins"],  # type: ignore[union-attr]
            "learner_steps": arte.learner.step_count if arte.learner else None,
            "memory": arte.learner.memory.y.clone() if arte.learner else None,  # type: ignore[attr-defined]
            "seen": arte.samples_seen}  # fmt: skip


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return (
        all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
        and a["bins"] == b["bins"]
        and a["learner_steps"] == b["learner_steps"]
        and (a["memory"] is None or torch.equal(a["memory"], b["memory"]))
        and a["seen"] == b["seen"]
    )


def _edited(good: Path, out: Path, edit: Callable[[dict[str, Any]], None]) -> Path:
    obj = torch.load(good, weights_only=True)
    edit(obj)
    torch.save(obj, out)
    return out


def _last_model_tensor_wrong(obj: dict[str, Any]) -> None:
    model = obj["model"]
    last = list(model)[-1]
    model[last] = torch.zeros(3)


def _nan_first_weight(obj: dict[str, Any]) -> None:
    target = obj["learner"]["model"] if obj.get("learner") else obj["model"]
    first = next(iter(target))
    target[first] = torch.full_like(target[first], float("nan"))


def _three_edges(obj: dict[str, Any]) -> None:
    obj["bins"] = [0.1, 0.2, 0.3]


def _label_999(obj: dict[str, Any]) -> None:
    mem = obj["learner"]["extra"]["memory"]
    mem["y"][0] = 999


@pytest.mark.parametrize(
    ("method", "edit", "match"),
    [
        ("off", _last_model_tensor_wrong, "model tensor"),
        ("off", _nan_first_weight, "NaN"),
        ("er", _nan_first_weight, "NaN"),
        ("er", _three_edges, "4 classes"),
        ("off", _three_edges, "4 classes"),
        ("er", _label_999, "memory labels"),
    ],
)
def test_a_bad_field_raises_and_changes_nothing(
    method, edit, match, offline, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    arte = _fed(method, offline)
    good = arte.save(tmp_path / "good.pt")
    bad = _edited(good, tmp_path / "bad.pt", edit)
    before = _snapshot(arte)
    with pytest.raises(CheckpointError, match=match) as info:
        arte.load(bad)
    assert "\n" not in str(info.value)
    assert _same(before, _snapshot(arte))
    arte.load(good)  # a good file still loads afterwards


def test_a_flipped_byte_is_caught_by_the_archive_checksum(offline, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    arte = _fed("er", offline)
    good = arte.save(tmp_path / "good.pt")
    data = bytearray(good.read_bytes())
    # flip a byte inside the largest stored tensor (the memory's examples)
    import zipfile

    with zipfile.ZipFile(good) as zf:
        info = max(zf.infolist(), key=lambda i: i.file_size)
    h = info.header_offset  # the local header's name and extra lengths, then the data
    name_len = int.from_bytes(data[h + 26 : h + 28], "little")
    extra_len = int.from_bytes(data[h + 28 : h + 30], "little")
    offset = h + 30 + name_len + extra_len + info.file_size // 2
    data[offset] ^= 0x01
    bad = tmp_path / "flipped.pt"
    bad.write_bytes(bytes(data))
    before = _snapshot(arte)
    with pytest.raises(CheckpointError, match="corrupt"):
        arte.load(bad)
    assert _same(before, _snapshot(arte))


def test_an_off_model_of_another_width_is_one_clear_error(offline, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = save_offline(offline, tmp_path / "off32.pt")
    with pytest.raises(ConfigError, match="model_width=16") as info:
        Arte(ArteConfig(model_width=16), load_offline(path))
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="classes"):
        Arte(ArteConfig(num_classes=5), load_offline(path))


_SLOW_SAVE = """
import sys, time
from arte.core.io import atomic_write
def write(fh):
    fh.write(b"x" * 1_000_000)
    fh.flush()
    print("writing", flush=True)
    time.sleep(60)
atomic_write(sys.argv[1], write)
"""


def test_a_killed_save_leaves_the_old_file_and_its_temp_is_cleaned_next_time(
    tmp_path: Path,
) -> None:
    target = tmp_path / "state.pt"
    atomic_write_bytes(target, b"old")
    proc = subprocess.Popen(
        [sys.executable, "-c", _SLOW_SAVE, str(target)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "writing"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    temps = list(tmp_path.glob(".state.pt.*.tmp"))
    assert len(temps) == 1 and temps[0].stat().st_size == 1_000_000
    assert target.read_bytes() == b"old"
    time.sleep(0.01)
    atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"new"
    assert not list(tmp_path.glob(".state.pt.*.tmp"))
