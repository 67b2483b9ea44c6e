"""ROS1 and ROS2 bags without ROS: write what a robot records, read any bag back (rosbags 0.11).

The format follows the path, for writing and for reading:

- ``run.bag``: a ROS1 bag (one file; typestore ROS1 Noetic).
- ``run.mcap``: a ROS2 bag stored as one MCAP file (what Foxglove and ``ros2 bag play
  run.mcap`` open). rosbags writes a rosbag2 folder; the writer keeps only its ``.mcap`` file.
- ``run.db3``: a ROS2 bag stored as one sqlite3 file (the metadata.yaml is not kept).
- ``run`` (no suffix): a rosbag2 folder as ``ros2 bag record -o run`` makes it:
  ``run/metadata.yaml`` and ``run/run.db3`` (sqlite3). Reading, a folder may hold either storage.

Every bag is written under a temporary sibling (``.run.bag.partial-<random suffix>``) and renamed at
close, so a failure leaves no half-written bag under the final name. An existing bag is never
replaced unless ``overwrite=True``.

Message time (the bag's log time) is the message's header stamp. PointCloud2 is written with
fields x, y, z, intensity (float32, little-endian, point_step 16, height 1). MCAP chunks carry
the CRC-32 of their records (rosbags' writer leaves 0, "not computed"), so a flipped bit is
found when the bag is read.

Reading, a damaged bag (no index, cut short) is read up to the damage (`arte.io.salvage`):
`iter_messages(..., report=ReadReport())` yields the messages before it and puts where it
broke, and how to repair it, in `report.damage`; `bag_info` says it in `BagInfo.damage`. An
MCAP chunk that fails its CRC (or does not decompress or parse) costs that chunk only: it is
skipped, with the span of log time it held, and the rest of the bag is read.
`clock_segments` finds where a bag's clock jumped (in file order) and `iter_file_order`
reads one segment of it.
"""

from __future__ import annotations

import contextlib
import heapq
import os
import shutil
import struct
import tempfile
from binascii import crc32
from collections import Counter
from collections.abc import Callable, Generator, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, NamedTuple

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.rosbag2.storage_mcap import McapReader, McapWriter, msgsrc
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from arte.core.errors import InputError
from arte.core.types import ImuBatch, PointCloud, Pose
from arte.io.pointcloud2 import encode_points
from arte.io.salvage import (
    HINTS,
    BagDamage,
    ClockJump,
    ClockSplitter,
    Salvager,
    SkippedChunk,
    damage,
)

BagFormat = Literal["ros1", "ros2-mcap", "ros2-sqlite3"]

DEFAULT_TOPICS: dict[str, str] = {
    "points": "/os1_cloud_node/points",
    "imu": "/imu/data",
    "odom": "/odometry/filtered",
}
"""RELLIS-3D's topic names (its Ouster OS1, its IMU, its filtered odometry)."""

TOPIC_TYPES: dict[str, str] = {
    "points": "sensor_msgs/msg/PointCloud2",
    "imu": "sensor_msgs/msg/Imu",
    "odom": "nav_msgs/msg/Odometry",
}
"""The message type each role needs."""

_TF_MSGDEF = "geometry_msgs/TransformStamped[] transforms"
_NEVER = QosTime(2147483647, 4294967295)
_LATCHED = Qos(
    QosHistory.KEEP_LAST,
    1,
    QosReliability.RELIABLE,
    QosDurability.TRANSIENT_LOCAL,
    _NEVER,
    _NEVER,
    QosLiveliness.AUTOMATIC,
    _NEVER,
    avoid_ros_namespace_conventions=False,
)
"""/tf_static's QoS (transient local, as tf2's static broadcaster offers it)."""


class BagError(InputError):
    """A bag cannot be read or written: missing, unknown kind, not a bag, no such topic."""


class _CrcMcapWriter(McapWriter):
    """rosbags' MCAP storage with each chunk's CRC-32 (of its uncompressed records) written:
    rosbags writes 0 ("not computed"), and a reader then takes a flipped bit for data."""

    def close_chunk(self) -> None:
        crc = crc32(self.chunk.bio.getvalue())
        super().close_chunk()
        (start,) = struct.unpack_from("<Q", self.chunks[-1].getvalue(), 16)  # ChunkIndex
        end = self.bio.tell()
        self.bio.seek(start + 9 + 24)  # opcode, length, start/end time, uncompressed size
        self.bio.write(struct.pack("<I", crc))
        self.bio.seek(end)


_PLUGINS: Mapping[StoragePlugin, Any] = {
    **Writer2.STORAGE_PLUGINS,
    StoragePlugin.MCAP: _CrcMcapWriter,
}


class _Writer2(Writer2):
    """rosbags' rosbag2 writer with `_CrcMcapWriter` for MCAP."""

    STORAGE_PLUGINS = _PLUGINS


# --------------------------------------------------------------------------- paths and formats


def bag_format(path: str | Path) -> BagFormat:
    """The format a bag at `path` has (or will have when written); BagError when the name
    says none (suffix not .bag, .mcap, .db3, and not a folder name)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".bag":
        return "ros1"
    if suffix == ".mcap":
        return "ros2-mcap"
    if suffix == ".db3":
        return "ros2-sqlite3"
    if p.is_dir():
        return "ros2-mcap" if any(p.glob("*.mcap")) else "ros2-sqlite3"
    if suffix == "":
        return "ros2-sqlite3"
    raise BagError(
        f"{p}: unknown bag kind {p.suffix!r}; use .bag (ROS1), .mcap or .db3 (ROS2), "
        "or a folder name (a rosbag2 folder, sqlite3)"
    )


def _is_rosbag2_dir(p: Path) -> bool:
    return p.is_dir() and (p / "metadata.yaml").is_file()


def _storage_file(p: Path) -> Path | None:
    """The storage file of a bag: the file itself, or a rosbag2 folder's first .mcap / .db3
    (a folder a killed recorder left has no metadata.yaml yet)."""
    if not p.is_dir():
        return p
    files = sorted(p.glob("*.mcap")) or sorted(p.glob("*.db3"))
    return files[0] if files else None


def _check_readable(path: str | Path) -> Path:
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if p.is_dir():
        if not _is_rosbag2_dir(p) and _storage_file(p) is None:
            raise BagError(f"{p}: not a bag (a folder without a rosbag2 metadata.yaml)")
    else:
        bag_format(p)
    return p


# --------------------------------------------------------------------------- writing


def _ns(stamp_s: float, what: str) -> int:
    ns = int(round(float(stamp_s) * 1e9))
    if ns < 0:
        raise BagError(f"{what}: stamp {stamp_s!r} s is negative; bags hold times >= 0")
    return ns


class BagWriter:
    """Writes core types as ROS messages to a new bag (a context manager).

        with BagWriter("run.bag") as bag:
            bag.write_tf([("base_link", "lidar", extrinsic)], static=True)
            bag.write_pointcloud("/os1_cloud_node/points", cloud)
            bag.write_imu("/imu/data", batch)
            bag.write_odometry("/odometry/filtered", pose)

    The bag appears under its name at `close()` (the end of the `with`); if the block raises,
    nothing is left behind. Stamps must be >= 0 s. `counts` holds the messages written per
    topic. `typestore` (a rosbags Typestore) replaces the default one (ROS1 Noetic or ROS2
    Humble): `copy_bag` passes the source bag's.
    """

    def __init__(self, path: str | Path, overwrite: bool = False, *, typestore: Any = None) -> None:
        self.path = Path(path)
        self.format: BagFormat = bag_format(self.path)
        if self.path.exists() or self.path.is_symlink():
            if not overwrite:
                raise BagError(f"{self.path}: exists already (pass overwrite=True to replace it)")
            if self.path.is_dir() and not _is_rosbag2_dir(self.path):
                raise BagError(f"{self.path}: a folder that is not a rosbag2 bag; not replacing it")
        self.overwrite = overwrite
        self.counts: Counter[str] = Counter()
        self._ros1 = self.format == "ros1"
        if typestore is None:
            typestore = get_typestore(Stores.ROS1_NOETIC if self._ros1 else Stores.ROS2_HUMBLE)
            if "tf2_msgs/msg/TFMessage" not in typestore.types:  # Noetic's store lacks it
                typestore.register(get_types_from_msg(_TF_MSGDEF, "tf2_msgs/msg/TFMessage"))
        self._ts = typestore
        parent = self.path.parent if str(self.path.parent) else Path(".")
        if not parent.is_dir():
            raise BagError(f"{self.path}: the folder {parent} does not exist")
        self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.partial-", dir=parent))
        inner = self._tmp / (self.path.name if self.format == "ros1" or self._is_dir else "bag")
        self._inner = inner
        self._writer: Any
        if self._ros1:
            self._writer = Writer1(inner)
        else:
            plugin = StoragePlugin.MCAP if self.format == "ros2-mcap" else StoragePlugin.SQLITE3
            self._writer = _Writer2(inner, version=8, storage_plugin=plugin)
        self._conns: dict[str, Any] = {}
        self._open = False
        try:
            self._writer.open()
            self._open = True
        except Exception as exc:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise BagError(f"{self.path}: cannot create the bag ({exc})") from None

    @property
    def _is_dir(self) -> bool:
        return self.format == "ros2-sqlite3" and self.path.suffix.lower() != ".db3"

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # -- the generic part

    def _connection(self, topic: str, msgtype: str, latched: bool = False) -> Any:
        conn = self._conns.get(topic)
        if conn is not None:
            if conn.msgtype != msgtype:
                raise BagError(f"topic {topic} carries {conn.msgtype}, not {msgtype}")
            return conn
        if self._ros1:
            conn = self._writer.add_connection(
                topic, msgtype, typestore=self._ts, latching=1 if latched else None
            )
        else:
            conn = self._writer.add_connection(
                topic,
                msgtype,
                typestore=self._ts,
                offered_qos_profiles=[_LATCHED] if latched else (),
            )
        self._conns[topic] = conn
        return conn

    def write_message(
        self, topic: str, msgtype: str, msg: object, log_time_ns: int, latched: bool = False
    ) -> None:
        """Serialise any message of this bag's typestore and write it at `log_time_ns`."""
        if not self._open:
            raise BagError(f"{self.path}: the writer is closed")
        if log_time_ns < 0:
            raise BagError(f"{topic}: log time {log_time_ns} ns is negative")
        conn = self._connection(topic, msgtype, latched)
        if self._ros1:
            data = self._ts.serialize_ros1(msg, msgtype)
        else:
            data = self._ts.serialize_cdr(msg, msgtype)
        self._writer.write(conn, int(log_time_ns), data)
        self.counts[topic] += 1

    def _type(self, name: str) -> Any:
        return self._ts.types[name]

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        stamp = self._type("builtin_interfaces/msg/Time")(sec=sec, nanosec=nsec)
        if self._ros1:
            return self._type("std_msgs/msg/Header")(seq=0, stamp=stamp, frame_id=frame_id)
        return self._type("std_msgs/msg/Header")(stamp=stamp, frame_id=frame_id)

    def _vec(self, v: Sequence[float]) -> Any:
        return self._type("geometry_msgs/msg/Vector3")(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def _quat(self, wxyz: Sequence[float]) -> Any:
        w, x, y, z = (float(q) for q in wxyz)
        return self._type("geometry_msgs/msg/Quaternion")(x=x, y=y, z=z, w=w)

    # -- core types

    def write_pointcloud(
        self,
        topic: str,
        cloud: PointCloud,
        frame_id: str | None = None,
        intensity: np.ndarray | None = None,
    ) -> None:
        """One sensor_msgs/PointCloud2 (x, y, z, intensity float32; intensity zeros unless
        given as (N,)), in `frame_id` (default the cloud's frame), stamped `cloud.stamp_s`."""
        n = len(cloud)
        values = np.zeros(n, np.float32)
        if intensity is not None:
            values = np.asarray(intensity, np.float32).reshape(-1)
            if values.shape[0] != n:
                raise InputError(f"intensity has {values.shape[0]} values for {n} points")
        lay = encode_points(cloud.points, {"intensity": values})
        ns = _ns(cloud.stamp_s, topic)
        msg = lay.message(
            self._type("sensor_msgs/msg/PointCloud2"),
            self._type("sensor_msgs/msg/PointField"),
            header=self._header(ns, frame_id or cloud.frame),
            data=np.frombuffer(lay.data, np.uint8),
        )
        self.write_message(topic, "sensor_msgs/msg/PointCloud2", msg, ns)

    def write_imu(self, topic: str, batch: ImuBatch, frame_id: str = "base_link") -> None:
        """One sensor_msgs/Imu per sample (no orientation: orientation_covariance[0] = -1;
        the other covariances 0, "unknown")."""
        imu = self._type("sensor_msgs/msg/Imu")
        no_orientation = np.zeros(9, np.float64)
        no_orientation[0] = -1.0
        zeros = np.zeros(9, np.float64)
        for k in range(len(batch)):
            ns = _ns(batch.stamps_s[k], topic)
            msg = imu(
                header=self._header(ns, frame_id),
                orientation=self._quat((1.0, 0.0, 0.0, 0.0)),
                orientation_covariance=no_orientation,
                angular_velocity=self._vec(batch.angular_velocity[k]),
                angular_velocity_covariance=zeros,
                linear_acceleration=self._vec(batch.linear_acceleration[k]),
                linear_acceleration_covariance=zeros,
            )
            self.write_message(topic, "sensor_msgs/msg/Imu", msg, ns)

    def write_odometry(
        self,
        topic: str,
        pose: Pose,
        frame_id: str = "odom",
        child_frame_id: str = "base_link",
        twist: tuple[Sequence[float], Sequence[float]] | None = None,
    ) -> None:
        """One nav_msgs/Odometry: `pose` of `child_frame_id` in `frame_id`; `twist` =
        (linear m/s, angular rad/s) in the child frame, zeros when None. Covariances 0."""
        ns = _ns(pose.stamp_s, topic)
        lin, ang = twist if twist is not None else ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        zeros = np.zeros(36, np.float64)
        msg = self._type("nav_msgs/msg/Odometry")(
            header=self._header(ns, frame_id),
            child_frame_id=child_frame_id,
            pose=self._type("geometry_msgs/msg/PoseWithCovariance")(
                pose=self._type("geometry_msgs/msg/Pose")(
                    position=self._type("geometry_msgs/msg/Point")(
                        x=pose.position[0], y=pose.position[1], z=pose.position[2]
                    ),
                    orientation=self._quat(pose.orientation),
                ),
                covariance=zeros,
            ),
            twist=self._type("geometry_msgs/msg/TwistWithCovariance")(
                twist=self._type("geometry_msgs/msg/Twist")(
                    linear=self._vec(lin), angular=self._vec(ang)
                ),
                covariance=zeros,
            ),
        )
        self.write_message(topic, "nav_msgs/msg/Odometry", msg, ns)

    def write_tf(self, transforms: Sequence[tuple[str, str, Pose]], static: bool = False) -> None:
        """One tf2_msgs/TFMessage on /tf (or /tf_static, latched, when `static`): each
        (parent, child, pose of child in parent) stamped with its pose's stamp; the message's
        log time is the latest stamp."""
        if not transforms:
            raise InputError("write_tf needs at least one transform")
        ts_type = self._type("geometry_msgs/msg/TransformStamped")
        items = []
        for parent, child, pose in transforms:
            ns = _ns(pose.stamp_s, "/tf")
            items.append(
                ts_type(
                    header=self._header(ns, parent),
                    child_frame_id=child,
                    transform=self._type("geometry_msgs/msg/Transform")(
                        translation=self._vec(pose.position), rotation=self._quat(pose.orientation)
                    ),
                )
            )
        log_ns = max(_ns(p.stamp_s, "/tf") for _, _, p in transforms)
        msg = self._type("tf2_msgs/msg/TFMessage")(transforms=items)
        topic = "/tf_static" if static else "/tf"
        self.write_message(topic, "tf2_msgs/msg/TFMessage", msg, log_ns, latched=static)

    # -- closing

    def close(self) -> None:
        """Finish the bag and move it to its final name (replacing an old one if allowed)."""
        if not self._open:
            return
        self._open = False
        try:
            self._writer.close()
            if self.format == "ros1" or self._is_dir:
                built = self._inner
            else:  # a rosbag2 folder holding one storage file: keep only that file
                suffix = ".mcap" if self.format == "ros2-mcap" else ".db3"
                built = next(self._inner.glob(f"*{suffix}"))
            if self.path.exists():
                if not self.overwrite:
                    raise BagError(f"{self.path}: appeared while writing; not replacing it")
                if self.path.is_dir():
                    shutil.rmtree(self.path)
                else:
                    self.path.unlink()
            os.replace(built, self.path)
        finally:
            shutil.rmtree(self._tmp, ignore_errors=True)

    def abort(self) -> None:
        """Drop the bag being written (nothing appears under its name)."""
        if self._open:
            self._open = False
            with contextlib.suppress(Exception):  # the partial bag goes whatever happened
                self._writer.close()
        shutil.rmtree(self._tmp, ignore_errors=True)


# --------------------------------------------------------------------------- reading


class BagMessage(NamedTuple):
    """One message of a bag: its topic, ROS2-style type name, log time and the message."""

    topic: str
    msgtype: str
    log_time_ns: int
    msg: object


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """What a bag holds on one topic (times are log times, ns). A dataclass, not a NamedTuple:
    a field `count` would hide tuple.count."""

    topic: str
    msgtype: str
    count: int
    first_ns: int
    last_ns: int

    @property
    def rate_hz(self) -> float:
        """(count - 1) / (last - first); 0 when fewer than two messages or no time span."""
        span = (self.last_ns - self.first_ns) / 1e9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0

    @property
    def first_s(self) -> float:
        return self.first_ns / 1e9

    @property
    def last_s(self) -> float:
        return self.last_ns / 1e9


class BagInfo(NamedTuple):
    """A bag's summary: its format and, per topic (sorted by name), a TopicInfo."""

    path: Path
    format: BagFormat
    topics: Mapping[str, TopicInfo]
    start_ns: int
    end_ns: int
    damage: BagDamage | None = None
    """Where the bag broke (its messages are counted up to there), or None."""

    @property
    def duration_s(self) -> float:
        """From the first message to the last, seconds."""
        return max(0, self.end_ns - self.start_ns) / 1e9

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())


class _GuardedMcapReader(McapReader):
    """rosbags' MCAP storage reader (0.11) whose chunks are read each in a guard: a chunk that
    fails its CRC, or does not decompress or parse, is skipped and noted in `skipped` (offset,
    the span of log time its index gives) instead of ending the read; the other chunks are
    merged in log-time order as rosbags merges them. Only the indexed path (with a chunk
    index) is guarded; a file without one is read by `Salvager`, which skips alike."""

    skipped: list[SkippedChunk]

    def messages(
        self,
        connections: Any,
        start: int | None = None,
        stop: int | None = None,
    ) -> Generator[tuple[Any, int, bytes], None, None]:
        if not self.chunks:
            yield from super().messages(connections, start, stop)
            return
        assert self.bio is not None
        channel_map = {conn.id: conn for conn in connections}
        sources = [
            self._guard(
                chunk,
                msgsrc(
                    chunk,
                    channel_map,
                    chunk.message_start_time if start is None else start,
                    chunk.message_end_time + 1 if stop is None else stop,
                    self.bio,
                ),
            )
            for chunk in self.chunks
            if (start is None or start < chunk.message_end_time + 1)
            and (stop is None or chunk.message_start_time < stop)
            and any(chunk.channel_count.get(cid, 0) for cid in channel_map)
        ]
        for timestamp, offset, connection, data in heapq.merge(*sources):
            if not offset:
                continue
            yield connection, timestamp, data

    def _guard(self, chunk: Any, source: Iterator[Any]) -> Iterator[Any]:
        try:
            yield from source
        except Exception as exc:  # this chunk only: the others are read
            self.skipped.append(
                SkippedChunk(
                    int(chunk.chunk_start_offset),
                    int(chunk.message_start_time),
                    int(chunk.message_end_time),
                    f"chunk at byte {chunk.chunk_start_offset:,}: {type(exc).__name__}: {exc}",
                )
            )


def _guard_mcap(reader: AnyReader) -> list[SkippedChunk]:
    """Make the MCAP storages of an open AnyReader skip unreadable chunks; the list they note
    them in."""
    skipped: list[SkippedChunk] = []
    for r in reader.readers:
        storage = getattr(r, "storage", None)
        storages = list(getattr(storage, "storages", [])) or [storage]
        for st in storages:
            if type(st) is McapReader:
                st.__class__ = _GuardedMcapReader
                assert isinstance(st, _GuardedMcapReader)
                st.skipped = skipped
    return skipped


def _skip_damage(p: Path, skipped: list[SkippedChunk], read: int, last: int | None) -> BagDamage:
    """The damage of a bag read to its end past the MCAP chunks it skipped."""
    path = _storage_file(p) or p
    first = min(skipped, key=lambda c: c.offset)
    detail = f"{len(skipped)} chunk(s) unreadable: {first.detail}"
    ordered = sorted(skipped, key=lambda c: c.offset)
    return damage(path, bag_format(p), detail, first.offset, read, last).with_skipped(ordered)


def _reader(p: Path) -> AnyReader:
    """An AnyReader for `p` (ROS2 bags fall back to Humble's types if they carry none)."""
    ros1 = p.is_file() and p.suffix.lower() == ".bag"
    default = None if ros1 else get_typestore(Stores.ROS2_HUMBLE)
    try:
        return AnyReader([p], default_typestore=default)
    except Exception as exc:
        raise BagError(f"{p}: not a readable bag ({exc})") from None


class _Open:
    """AnyReader opened with its errors as BagError."""

    def __init__(self, path: str | Path) -> None:
        self.path = _check_readable(path)
        self.reader = _reader(self.path)

    def __enter__(self) -> AnyReader:
        try:
            self.reader.open()
        except Exception as exc:
            raise BagError(f"{self.path}: not a readable bag ({exc})") from None
        return self.reader

    def __exit__(self, *exc: object) -> None:
        self.reader.close()


def _select(reader: AnyReader, path: Path, topics: Iterable[str] | None) -> list[Any]:
    if topics is None:
        return list(reader.connections)
    wanted = list(topics)
    have = {c.topic for c in reader.connections}
    missing = [t for t in wanted if t not in have]
    if missing:
        raise BagError(
            f"{path}: no topic {', '.join(missing)}; the bag has {', '.join(sorted(have)) or 'none'}"
        )
    return [c for c in reader.connections if c.topic in set(wanted)]


@dataclass(slots=True)
class ReadReport:
    """What `iter_messages` met besides messages: `damage` (where the bag broke, None if it
    read to its end) and `salvaged` (read record by record: the index was unusable)."""

    damage: BagDamage | None = None
    salvaged: bool = False


def _count_skip(counter: Counter[str] | None, topic: str) -> None:
    if counter is not None:
        counter["skipped"] += 1
        counter[f"skipped:{topic}"] += 1


def _salvager(p: Path, why: str) -> Salvager:
    """A Salvager for the bag at `p`, or BagError if what is there is no bag at all."""
    storage = _storage_file(p)
    fmt = bag_format(p)
    if storage is None or not _looks_like(storage, fmt):
        raise BagError(f"{p}: not a readable bag ({why})")
    return Salvager(storage, fmt)


def _looks_like(storage: Path, fmt: str) -> bool:
    """Whether the file starts as a bag of `fmt` does (its magic)."""
    magic = {"ros1": b"#ROSBAG V2.0\n", "ros2-mcap": b"\x89MCAP0\r\n"}.get(
        fmt, b"SQLite format 3\x00"
    )
    try:
        with open(storage, "rb") as fh:
            return fh.read(len(magic)) == magic
    except OSError:
        return False


def _locate(p: Path, detail: str, read: int, last_ns: int | None) -> BagDamage:
    """The damage rosbags met mid-way (`detail`), with the byte offset or row a record-by-
    record scan of the file finds (rosbags reads in time order: `read` and `last_ns` are
    what it gave before)."""
    fmt = bag_format(p)
    offset = row = None
    storage = _storage_file(p)
    if storage is not None and _looks_like(storage, fmt):
        scan = Salvager(storage, fmt)
        with contextlib.suppress(Exception):
            for _ in scan.messages():
                pass
        if scan.damage is not None:
            offset, row = scan.damage.offset, scan.damage.row
    path = storage or p
    return BagDamage(
        str(path), fmt, detail, offset, row, read, last_ns, HINTS[fmt].format(path=path)
    )


def iter_messages(
    path: str | Path,
    topics: Iterable[str] | None = None,
    counter: Counter[str] | None = None,
    report: ReadReport | None = None,
) -> Iterator[BagMessage]:
    """The messages of a bag (ROS1 or ROS2), deserialised, in log-time order; only `topics`
    when given (BagError naming the bag's topics if one is missing).

    A message that fails to deserialise is skipped and counted in `counter`: "skipped" and
    "skipped:<topic>".

    A damaged bag (`arte.io.salvage`): without `report`, BagError saying where it broke and
    how to repair it. With `report`, the messages before the damage are yielded and the
    damage goes into `report.damage`; an MCAP chunk that cannot be read is skipped (in
    `report.damage.skipped`, with its span of log time) and the rest of the bag is read. A bag whose index is unusable is then read record by
    record (`report.salvaged`): in file order (a chunk's messages in time order), and the
    topics cannot be checked beforehand (a missing one yields nothing)."""
    p = _check_readable(path)
    try:
        opened = _Open(p)
        reader = opened.__enter__()
    except BagError as exc:
        scan = _salvager(p, str(exc).split("(", 1)[-1].rstrip(")"))
        if report is None:
            for _ in scan.messages():
                pass
            where = scan.damage.describe() if scan.damage else ""
            raise BagError(f"{exc}; {where or HINTS[scan.format].format(path=p)}") from None
        report.salvaged = True
        wanted = set(topics) if topics is not None else None
        for got in scan.messages():
            if wanted is not None and got.topic not in wanted:
                continue
            try:
                decoded = scan.deserialize(got.data, got.msgtype)
            except Exception:  # bad sensor data is dropped and counted
                _count_skip(counter, got.topic)
                continue
            yield BagMessage(got.topic, got.msgtype, int(got.log_time_ns), decoded)
        report.damage = scan.damage
        return
    skipped = _guard_mcap(reader) if report is not None else []
    try:
        conns = _select(reader, p, topics)
        if not conns:
            return
        read, last = 0, None
        it = reader.messages(connections=conns)
        while True:
            try:
                conn, log_ns, raw = next(it)
            except StopIteration:
                break
            except Exception as exc:  # a chunk that fails its CRC, a cut record
                dmg = _locate(p, f"{type(exc).__name__}: {exc}", read, last)
                if report is None:
                    raise BagError(dmg.describe()) from None
                report.damage = dmg
                return
            read, last = read + 1, int(log_ns)
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:  # bad sensor data is dropped and counted
                _count_skip(counter, conn.topic)
                continue
            yield BagMessage(conn.topic, conn.msgtype, int(log_ns), msg)
        if skipped and report is not None:
            report.damage = _skip_damage(p, skipped, read, last)
    finally:
        opened.__exit__(None, None, None)


def bag_info(path: str | Path) -> BagInfo:
    """Topics, types, counts, rates and times of a bag (reads it once, without
    deserialising). A damaged bag's messages are counted up to the damage, which is in
    `BagInfo.damage`; BagError only when it is no bag at all."""
    p = _check_readable(path)
    types: dict[str, str] = {}
    count: Counter[str] = Counter()
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    dmg: BagDamage | None = None

    def note(t: str, log_ns: int) -> None:
        count[t] += 1
        first[t] = min(first.get(t, log_ns), log_ns)
        last[t] = max(last.get(t, log_ns), log_ns)

    try:
        opened = _Open(p)
        reader = opened.__enter__()
    except BagError as exc:
        scan = _salvager(p, str(exc).split("(", 1)[-1].rstrip(")"))
        for got in scan.messages():
            types.setdefault(got.topic, got.msgtype)
            note(got.topic, got.log_time_ns)
        dmg = scan.damage
    else:
        try:
            skipped = _guard_mcap(reader)
            for c in reader.connections:
                types.setdefault(c.topic, c.msgtype)
            read, latest = 0, None
            try:
                for conn, log_ns, _ in reader.messages():
                    note(conn.topic, log_ns)
                    read, latest = read + 1, int(log_ns)
                if skipped:
                    dmg = _skip_damage(p, skipped, read, latest)
            except Exception as exc:  # a cut record
                dmg = _locate(p, f"{type(exc).__name__}: {exc}", read, latest)
        finally:
            opened.__exit__(None, None, None)
    infos = {
        t: TopicInfo(t, types[t], count[t], first.get(t, 0), last.get(t, 0)) for t in sorted(types)
    }
    start = min(first.values(), default=0)
    end = max(last.values(), default=0)
    return BagInfo(p, bag_format(p), infos, start, end, dmg)


@dataclass(frozen=True, slots=True)
class ClockSegments:
    """Where a bag's log time jumped, in file order (`ClockSplitter`): `segment_of[i]` is the
    segment of the i-th message of `iter_file_order` (-1: a lone message off its topic's clock,
    left out), `jumps` where each segment after the first starts."""

    segment_of: tuple[int, ...]
    jumps: tuple[ClockJump, ...]
    glitches: int

    @property
    def count(self) -> int:
        return len(self.jumps) + 1


def _file_order_salvager(p: Path) -> Salvager | None:
    """A Salvager reading `p` in file order, or None when the bag is no single storage file (a
    rosbag2 folder split over several files) or does not look like a bag."""
    if p.is_dir() and len(list(p.glob("*.mcap")) + list(p.glob("*.db3"))) != 1:
        return None
    storage = _storage_file(p)
    fmt = bag_format(p)
    if storage is None or not _looks_like(storage, fmt):
        return None
    return Salvager(storage, fmt, file_order=True)


def clock_segments(
    path: str | Path,
    topics: Iterable[str],
    forward_s: float,
    steady: Iterable[str] = (),
) -> ClockSegments | None:
    """The clock segments of the messages on `topics`, read in file order (one read of the
    bag, not deserialised): where a topic's log time goes back by more than `CLOCK_BACK_S` or
    forward by more than `forward_s` (`ClockSplitter`). Messages on `steady` topics (latched
    /tf_static) are never a jump and belong to segment 0. None when the bag cannot be read in
    file order (a rosbag2 folder of several files): read it by log time."""
    p = _check_readable(path)
    scan = _file_order_salvager(p)
    if scan is None:
        return None
    wanted, fixed = set(topics), set(steady)
    split = ClockSplitter(forward_s)
    for got in scan.messages():
        if got.topic in fixed:
            split.segment_of.append(0)
        elif got.topic in wanted:
            split.add(got.topic, int(got.log_time_ns))
    split.finish()
    return ClockSegments(tuple(split.segment_of), tuple(split.jumps), split.glitches)


def iter_file_order(
    path: str | Path,
    topics: Iterable[str],
    keep: Callable[[int], bool] | None = None,
    counter: Counter[str] | None = None,
    report: ReadReport | None = None,
) -> Iterator[BagMessage]:
    """The messages on `topics` in file order (the order they were recorded), deserialised;
    with `keep`, only the i-th (counting the messages on `topics` from 0, as `clock_segments`
    does) when `keep(i)`. Undeserialisable messages are skipped and counted as in
    `iter_messages`; damage (a cut, MCAP chunks skipped) goes into `report.damage`. BagError
    when the bag cannot be read in file order (see `clock_segments`)."""
    p = _check_readable(path)
    scan = _file_order_salvager(p)
    if scan is None:
        raise BagError(f"{p}: cannot be read in file order (not one storage file)")
    wanted = set(topics)
    i = -1
    for got in scan.messages():
        if got.topic not in wanted:
            continue
        i += 1
        if keep is not None and not keep(i):
            continue
        try:
            decoded = scan.deserialize(got.data, got.msgtype)
        except Exception:  # bad sensor data is dropped and counted
            _count_skip(counter, got.topic)
            continue
        yield BagMessage(got.topic, got.msgtype, int(got.log_time_ns), decoded)
    if report is not None:
        report.damage = scan.damage
        report.salvaged = True


def suggest_topics(info: BagInfo) -> dict[str, str | None]:
    """For "points", "imu" and "odom", the topic to read: by message type, RELLIS-3D's name
    (`DEFAULT_TOPICS`) when the bag has it, else the highest-rate topic of that type (then the
    most messages, then the name); None when the bag has no topic of the type."""
    out: dict[str, str | None] = {}
    for role, msgtype in TOPIC_TYPES.items():
        candidates = [t for t in info.topics.values() if t.msgtype == msgtype]
        default = DEFAULT_TOPICS[role]
        if any(t.topic == default for t in candidates):
            out[role] = default
        elif candidates:
            best = max(candidates, key=lambda t: (t.rate_hz, t.count, [-ord(c) for c in t.topic]))
            out[role] = best.topic
        else:
            out[role] = None
    return out


def copy_bag(
    src: str | Path,
    dst: str | Path,
    edit: Callable[[BagMessage], BagMessage | None],
    overwrite: bool = False,
    counter: Counter[str] | None = None,
) -> Counter[str]:
    """Copy `src` to `dst` (ROS1 to ROS1, ROS2 to ROS2) through `edit`, which returns the
    message to write (possibly changed: stamps, log time) or None to drop it. Types and
    definitions are the source's; /tf_static stays latched. Returns the counts written per
    topic; messages that fail to deserialise are skipped and counted in `counter`."""
    src_p, dst_p = _check_readable(src), Path(dst)
    if (bag_format(src_p) == "ros1") != (bag_format(dst_p) == "ros1"):
        raise BagError(f"{src_p} -> {dst_p}: copying between ROS1 and ROS2 is not supported")
    with _Open(src_p) as reader, BagWriter(dst_p, overwrite, typestore=reader.typestore) as out:
        for conn, log_ns, raw in reader.messages():
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:  # dropped and counted
                if counter is not None:
                    counter["skipped"] += 1
                    counter[f"skipped:{conn.topic}"] += 1
                continue
            kept = edit(BagMessage(conn.topic, conn.msgtype, int(log_ns), msg))
            if kept is None:
                continue
            out.write_message(
                kept.topic,
                kept.msgtype,
                kept.msg,
                kept.log_time_ns,
                latched=kept.topic == "/tf_static",
            )
        return Counter(out.counts)
