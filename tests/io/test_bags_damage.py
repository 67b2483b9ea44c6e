"""Damaged bags: MCAP chunks written with real CRCs and a flipped bit found on reading (the
chunk skipped, the rest read); bags
cut short (ROS1, MCAP, db3, a rosbag2 folder left without metadata.yaml) read up to the cut,
every message read being one the bag holds; where they broke and how to repair them. And
StreamConfig's bounds."""

from __future__ import annotations

import shutil
import struct
from binascii import crc32
from pathlib import Path

import numpy as np
import pytest

from arte.core import ConfigError, ImuBatch
from arte.io.bags import BagError, BagWriter, ReadReport, bag_info, iter_messages
from arte.io.stream import StreamConfig

IMU = "/imu/data"
N = 4000  # Imu messages of ~300 bytes: several 1 MiB MCAP chunks, ROS1 chunks of 768 kB


def _write(path: Path) -> Path:
    rng = np.random.default_rng(0)
    batch = ImuBatch(
        100.0 + np.arange(N) * 0.005,
        rng.normal(size=(N, 3)).astype(np.float32),
        rng.normal(size=(N, 3)).astype(np.float32),
    )
    with BagWriter(path) as bag:
        bag.write_imu(IMU, batch)
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("damage")
    return {name: _write(tmp / name) for name in ("run.bag", "run.mcap", "run.db3", "run")}


def _chunks(data: bytes) -> list[tuple[int, int, int, int]]:
    """(offset, uncompressed size, crc, records start) of each MCAP chunk in file order."""
    out, pos = [], 8
    while pos < len(data):
        op = data[pos]
        (n,) = struct.unpack_from("<Q", data, pos + 1)
        if op == 0x06:
            _, _, size, crc = struct.unpack_from("<QQQI", data, pos + 9)
            (clen,) = struct.unpack_from("<I", data, pos + 9 + 28)
            out.append((pos, size, crc, pos + 9 + 28 + 4 + clen + 8))
        if op == 0x0F:
            break
        pos += 9 + n
    return out


def test_mcap_chunks_carry_their_crc(bags: dict[str, Path]) -> None:
    data = bags["run.mcap"].read_bytes()
    chunks = _chunks(data)
    assert len(chunks) >= 2
    for _, size, crc, start in chunks:
        assert crc != 0 and crc == crc32(data[start : start + size])
    assert sum(1 for _ in iter_messages(bags["run.mcap"])) == N


@pytest.mark.parametrize("which", [0, -1])
def test_a_flipped_bit_in_mcap_costs_its_chunk_only(
    bags: dict[str, Path], tmp_path: Path, which: int
) -> None:
    data = bytearray(bags["run.mcap"].read_bytes())
    off, size, _, start = _chunks(bytes(data))[which]
    data[start + size // 2] ^= 0x04
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    info = bag_info(bad)
    assert info.damage is not None and "checksum" in info.damage.detail.lower()
    assert info.damage.offset == off and "mcap recover" in info.damage.hint
    (lost,) = info.damage.skipped
    assert lost.offset == off and lost.start_ns < lost.end_ns
    with pytest.raises(BagError, match=r"damaged at byte .*mcap recover"):
        list(iter_messages(bad))  # without a report: refused, as any damage
    report = ReadReport()
    got = list(iter_messages(bad, report=report))
    assert report.damage is not None and report.damage.skipped == (lost,)
    assert report.damage.messages_read == len(got) == info.topics[IMU].count
    assert "1 chunk(s) skipped" in report.damage.describe()
    # what was read is every message of the bag but those of the chunk skipped, in order
    stamps = [round((100.0 + k * 0.005) * 1e9) for k in range(N)]
    assert [m.log_time_ns for m in got] == [
        t for t in stamps if not lost.start_ns <= t <= lost.end_ns
    ]


def test_a_cut_mcap_with_a_flipped_chunk_reads_past_it_up_to_the_cut(
    bags: dict[str, Path], tmp_path: Path
) -> None:
    data = bytearray(bags["run.mcap"].read_bytes())
    chunks = _chunks(bytes(data))
    _, size, _, start = chunks[0]
    data[start + size // 3] ^= 0x01
    cut = tmp_path / "cut.mcap"  # no summary, no index: read record by record
    last = chunks[-1][0]
    cut.write_bytes(bytes(data[: last + (len(data) - last) // 2]))
    report = ReadReport()
    got = list(iter_messages(cut, [IMU], report=report))
    assert report.salvaged and report.damage is not None
    (lost,) = report.damage.skipped
    assert lost.offset == chunks[0][0]
    assert got and min(m.log_time_ns for m in got) > lost.end_ns  # the chunks between read
    assert "1 chunk(s) skipped" in report.damage.where()


@pytest.mark.parametrize("name", ["run.bag", "run.mcap", "run.db3"])
@pytest.mark.parametrize("frac", [0.3, 0.75, 0.97])
def test_a_cut_bag_reads_up_to_the_cut(
    bags: dict[str, Path], tmp_path: Path, name: str, frac: float
) -> None:
    data = bags[name].read_bytes()
    cut = tmp_path / name
    cut.write_bytes(data[: int(len(data) * frac)])
    report = ReadReport()
    got = list(iter_messages(cut, [IMU], report=report))
    assert report.salvaged and report.damage is not None
    stamps = {round((100.0 + k * 0.005) * 1e9) for k in range(N)}
    assert all(m.log_time_ns in stamps for m in got)  # nothing invented
    assert len({m.log_time_ns for m in got}) == len(got) < N
    if frac >= 0.75:
        assert len(got) > 0.4 * N
    hint = {"run.bag": "rosbag reindex", "run.mcap": "mcap recover", "run.db3": "sqlite3"}[name]
    assert hint in report.damage.describe() and report.damage.messages_read == len(got)
    info = bag_info(cut)
    assert info.damage is not None and info.topics[IMU].count == len(got)
    with pytest.raises(BagError, match=hint):
        list(iter_messages(cut))


def test_a_rosbag2_folder_without_metadata_is_read(bags: dict[str, Path], tmp_path: Path) -> None:
    folder = tmp_path / "killed"
    shutil.copytree(bags["run"], folder)
    (folder / "metadata.yaml").unlink()  # what a killed `ros2 bag record` leaves
    report = ReadReport()
    assert sum(1 for _ in iter_messages(folder, report=report)) == N
    assert report.salvaged and report.damage is None


def test_garbage_is_still_no_bag(tmp_path: Path) -> None:
    for name in ("junk.bag", "junk.mcap", "junk.db3"):
        (tmp_path / name).write_bytes(b"not a bag at all" * 10)
        with pytest.raises(BagError, match="not a readable bag"):
            list(iter_messages(tmp_path / name, report=ReadReport()))
        with pytest.raises(BagError, match="not a readable bag"):
            bag_info(tmp_path / name)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("scan_wait_s", 0.0),
        ("scan_wait_s", 120.0),
        ("idle_cycle_s", float("nan")),
        ("max_clock_jump_s", -1.0),
        ("max_clock_jump_s", 1e9),
        ("max_pending_s", float("inf")),
        ("gap_s", True),
        ("max_pending_scans", 0),
        ("max_pending_scans", 10**6),
        ("max_pending_scans", 2.0),
    ],
)
def test_stream_config_refuses_values_that_make_no_sense(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=rf"StreamConfig\.{field} .*{value!r}"):
        StreamConfig(**{field: value})  # type: ignore[arg-type]


def test_stream_config_refuses_a_wait_longer_than_the_buffers() -> None:
    with pytest.raises(ConfigError, match=r"scan_wait_s 5\.0 .*max_pending_s 2\.0"):
        StreamConfig(scan_wait_s=5.0, max_pending_s=2.0)
