"""What is left of a damaged bag: its messages up to the damage, and where it broke.

rosbags refuses a bag whose index or end is missing (a recorder killed mid-way, a copy cut
short) and stops at a chunk whose checksum fails. Here each storage is read record by record
from its start, as its repair tools do, until the first record that cannot be read:

- ROS1 ``.bag`` (format 2.0): the records in file order (bag header, chunks, connections);
  each chunk's connection and message records, the messages of a chunk in time order. A cut
  uncompressed chunk gives the messages it holds whole. Repair: ``rosbag reindex BAG``.
- MCAP: magic, then records (schema, channel, message, chunk; the data section ends at
  DataEnd). A chunk's CRC, when written (not 0), is checked: a chunk that fails it, or fails
  to decompress or to parse, is skipped (`SkippedChunk`: its offset and the span of log time
  it held, from its header) and the records after it are read; the record's length, outside
  the chunk's data, says where the next one starts. Repair: ``mcap recover BAG -o
  FIXED.mcap`` (the mcap CLI).
- sqlite3 ``.db3``: a copy of the file whose header claims only the pages that are there
  (sqlite trusts the header's page count and calls a cut file malformed), then the
  ``messages`` table in row order until a page is missing. Repair: ``sqlite3 BAG ".recover"
  | sqlite3 FIXED.db3`` and, for a rosbag2 folder, ``ros2 bag reindex`` for its metadata.

`BagDamage` says where reading stopped: the byte offset (ROS1, MCAP) or the row (db3), the
messages read before it, the last log time, the MCAP chunks skipped on the way (with the time
they held) and the repair hint. ROS1 bags and db3 files carry no checksums: a flipped byte
there is read as data, and only the value checks downstream (PointCloud2 layout, poses, IMU
ranges, the odometry motion bound) can drop what it garbles.

`ClockSplitter` cuts a bag's messages, in file order, into clock segments where the log time
jumps (back by more than `CLOCK_BACK_S`, or forward by more than a bound): `arte bag process`
runs the segments one after another instead of merging two timelines by log time. Only rosbags' typesys and
decompressors are used; this module is part of `arte.io` (rosbags lives only there).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sqlite3
import struct
import tempfile
from binascii import crc32
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.msg import normalize_msgtype

HINTS = {
    "ros1": "repair it with `rosbag reindex {path}` (ROS1; keeps a .orig.bag backup)",
    "ros2-mcap": "repair it with `mcap recover {path} -o fixed.mcap` (the mcap CLI)",
    "ros2-sqlite3": (
        'copy what is readable with `sqlite3 {path} ".recover" | sqlite3 fixed.db3`; '
        "in a rosbag2 folder, `ros2 bag reindex` rebuilds its metadata.yaml"
    ),
}
"""How to repair a damaged bag, by format."""


class SkippedChunk(NamedTuple):
    """An MCAP chunk that could not be read (its CRC failed, it did not decompress or parse)
    and was skipped: its byte offset, the log times its header says it held, and why."""

    offset: int
    start_ns: int
    end_ns: int
    detail: str

    @property
    def lost_s(self) -> float:
        """The span of log time lost, seconds."""
        return max(0, self.end_ns - self.start_ns) / 1e9


class BagDamage(NamedTuple):
    """Where a bag broke.

    Attributes:
        path: the storage file.
        format: "ros1", "ros2-mcap" or "ros2-sqlite3".
        detail: what could not be read.
        offset: the byte offset of the record that could not be read (ROS1, MCAP), or None.
        row: the last message row read whole (db3), or None.
        messages_read: messages read before the damage (every topic).
        last_time_ns: the log time of the last message read, or None.
        hint: how to repair it.
        skipped: the MCAP chunks skipped (the rest of the bag was read past them).
    """

    path: str
    format: str
    detail: str
    offset: int | None
    row: int | None
    messages_read: int
    last_time_ns: int | None
    hint: str
    skipped: tuple[SkippedChunk, ...] = ()

    @property
    def lost_s(self) -> float:
        """Log time held by the chunks skipped, seconds."""
        return sum(c.lost_s for c in self.skipped)

    def where(self) -> str:
        """'at byte 1234' / 'after row 56', with the messages and time before it, and the
        chunks skipped."""
        parts = []
        if self.offset is not None:
            parts.append(f"at byte {self.offset:,}")
        if self.row is not None:
            parts.append(f"after message row {self.row:,}")
        parts.append(f"after {self.messages_read:,} messages")
        if self.last_time_ns is not None:
            parts.append(f"last log time {self.last_time_ns / 1e9:.3f} s")
        if self.skipped:
            spans = "; ".join(
                f"{c.start_ns / 1e9:.3f}-{c.end_ns / 1e9:.3f} s" for c in self.skipped
            )
            parts.append(
                f"{len(self.skipped)} chunk(s) skipped, {self.lost_s:.3f} s of log time lost "
                f"({spans})"
            )
        return ", ".join(parts)

    def describe(self) -> str:
        """One line: the file, where it broke and why, and how to repair it."""
        return f"{self.path}: damaged {self.where()} ({self.detail}); {self.hint}"

    def to_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in self._asdict().items() if k != "skipped"}
        out["where"] = self.where()
        out["skipped_chunks"] = len(self.skipped)
        out["lost_s"] = self.lost_s
        out["lost_spans"] = [[c.start_ns / 1e9, c.end_ns / 1e9] for c in self.skipped]
        out["skipped"] = [c._asdict() for c in self.skipped]
        return out

    def with_skipped(self, skipped: list[SkippedChunk]) -> BagDamage:
        """This damage with the chunks skipped on the way."""
        return self._replace(skipped=tuple(skipped))


def damage(
    path: Path,
    fmt: str,
    detail: str,
    offset: int | None,
    read: int,
    last: int | None,
    row: int | None = None,
) -> BagDamage:
    """A BagDamage with the repair hint of `fmt`."""
    return BagDamage(str(path), fmt, detail, offset, row, read, last, HINTS[fmt].format(path=path))


class RawMessage(NamedTuple):
    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


class _Short(Exception):
    """A record runs past the end of the file or of its chunk."""


def _take(buf: memoryview, pos: int, n: int) -> tuple[memoryview, int]:
    if n < 0 or pos + n > len(buf):
        raise _Short(f"{n} bytes needed at {pos}, {len(buf) - pos} left")
    return buf[pos : pos + n], pos + n


class Salvager:
    """Reads a storage file record by record (see the module docstring). `messages()` yields
    raw messages in file order (a chunk's in time order, or as written with `file_order`) and
    stops at the first damage, which is then in `damage` (None if the file read to its end);
    MCAP chunks that cannot be read are skipped (`skipped`, and in `damage`). `deserialize`
    decodes one."""

    def __init__(self, path: Path, fmt: str, file_order: bool = False) -> None:
        self.path = Path(path)
        self.format = fmt
        self.file_order = file_order
        self.damage: BagDamage | None = None
        self.skipped: list[SkippedChunk] = []
        self.read = 0
        self.last_ns: int | None = None
        self._ros1 = fmt == "ros1"
        self._store = get_typestore(Stores.EMPTY)
        self._default: Any = None
        self._registered: set[str] = set()

    # -- types
    def _register(self, msgtype: str, encoding: str, text: str) -> None:
        if msgtype in self._registered:
            return
        self._registered.add(msgtype)
        try:
            if encoding in ("", "none") or not text.strip():
                raise ValueError("no definition")
            if encoding == "ros2idl":
                typs = get_types_from_idl(text)
            else:
                typs = get_types_from_msg(text, msgtype)
            self._store.register(typs)
        except Exception:  # no usable definition: ROS2's Humble types (as rosbags falls back)
            if self._default is None:
                self._default = get_typestore(Stores.ROS2_HUMBLE)

    def deserialize(self, data: bytes, msgtype: str) -> object:
        store = self._store if msgtype in self._store.types else self._default
        if store is None:
            raise KeyError(msgtype)
        if self._ros1:
            return store.deserialize_ros1(data, msgtype)
        return store.deserialize_cdr(data, msgtype)

    def _stop(self, detail: str, offset: int | None, row: int | None = None) -> None:
        self.damage = damage(self.path, self.format, detail, offset, self.read, self.last_ns, row)

    def messages(self) -> Iterator[RawMessage]:
        if self.format == "ros1":
            yield from self._ros1_messages()
        elif self.format == "ros2-mcap":
            yield from self._mcap_messages()
        else:
            yield from self._db3_messages()
        if self.skipped:
            if self.damage is None:
                first = self.skipped[0]
                self.damage = damage(
                    self.path, self.format, f"{len(self.skipped)} chunk(s) unreadable: "
                    f"{first.detail}", first.offset, self.read, self.last_ns,
                )  # fmt: skip
            self.damage = self.damage.with_skipped(self.skipped)

    def _emit(self, msgs: list[RawMessage]) -> Iterator[RawMessage]:
        if not self.file_order:
            msgs = sorted(msgs, key=lambda m: m.log_time_ns)
        for m in msgs:
            self.read += 1
            self.last_ns = m.log_time_ns
            yield m

    # -- ROS1
    @staticmethod
    def _header(buf: memoryview, pos: int) -> tuple[dict[str, bytes], int]:
        (n,) = struct.unpack("<I", _take(buf, pos, 4)[0])
        raw, pos = _take(buf, pos + 4, n)
        fields: dict[str, bytes] = {}
        i = 0
        while i < n:
            if i + 4 > n:
                raise _Short("header field size cut")
            (size,) = struct.unpack_from("<I", raw, i)
            i += 4
            if i + size > n:
                raise _Short("header field runs past its header")
            name, sep, value = bytes(raw[i : i + size]).partition(b"=")
            if not sep:
                raise ValueError("header field without '='")
            fields[name.decode("utf-8", "replace")] = value
            i += size
        return fields, pos

    def _ros1_records(
        self, buf: memoryview, pos: int
    ) -> Iterator[tuple[int, dict[str, bytes], memoryview, int]]:
        """(start offset, header, data, next offset) of each record from `pos`."""
        while pos < len(buf):
            start = pos
            head, pos = self._header(buf, pos)
            (n,) = struct.unpack("<I", _take(buf, pos, 4)[0])
            data, pos = _take(buf, pos + 4, n)
            yield start, head, data, pos

    def _ros1_conn(self, head: dict[str, bytes], data: memoryview, conns: dict[int, Any]) -> None:
        """A connection record: its data is one more header (type, md5sum, definition)."""
        cid = struct.unpack("<I", head["conn"])[0]
        fields, _ = self._header(memoryview(struct.pack("<I", len(data)) + bytes(data)), 0)
        msgtype = normalize_msgtype(fields["type"].decode())
        self._register(msgtype, "ros1msg", fields.get("message_definition", b"").decode())
        conns[cid] = (head["topic"].decode(), msgtype)

    def _ros1_messages(self) -> Iterator[RawMessage]:
        from rosbags.rosbag1.reader import decompressors

        with open(self.path, "rb") as fh, _mapped(fh) as buf:
            magic = bytes(buf[:13])
            if magic != b"#ROSBAG V2.0\n":
                self._stop(f"not a ROS1 2.0 bag (magic {magic[:12]!r})", 0)
                return
            conns: dict[int, Any] = {}
            pos = 13
            try:
                for start, head, data, nxt in self._ros1_records(buf, 13):
                    op = head.get("op", b"\x00")[0]
                    if op == 0x07:
                        self._ros1_conn(head, data, conns)
                    elif op == 0x05:
                        comp = head.get("compression", b"none").decode()
                        if comp not in decompressors:
                            raise ValueError(f"chunk compression {comp!r} unknown")
                        body = memoryview(decompressors[comp](bytes(data)))
                        yield from self._emit(self._ros1_chunk(body, conns, start))
                    pos = nxt  # the next record starts here
            except (_Short, ValueError, KeyError, struct.error, OSError, EOFError) as exc:
                cut = self._ros1_partial_chunk(buf, pos, conns)
                yield from self._emit(cut)
                self._stop(f"record unreadable: {exc}", pos)
                return
            except _ChunkDamage as exc:
                yield from self._emit(exc.messages)
                self._stop(str(exc), exc.offset)

    def _ros1_chunk(self, body: memoryview, conns: dict[int, Any], offset: int) -> list[RawMessage]:
        out: list[RawMessage] = []
        try:
            for _, head, data, _ in self._ros1_records(body, 0):
                op = head.get("op", b"\x00")[0]
                if op == 0x07:
                    self._ros1_conn(head, data, conns)
                elif op == 0x02:
                    cid = struct.unpack("<I", head["conn"])[0]
                    sec, nsec = struct.unpack("<II", head["time"])
                    topic, msgtype = conns[cid]
                    out.append(RawMessage(topic, msgtype, sec * 10**9 + nsec, bytes(data)))
        except (_Short, ValueError, KeyError, struct.error) as exc:
            raise _ChunkDamage(f"chunk at byte {offset:,} unreadable: {exc}", offset, out) from None
        return out

    def _ros1_partial_chunk(
        self, buf: memoryview, pos: int, conns: dict[int, Any]
    ) -> list[RawMessage]:
        """The whole messages of an uncompressed chunk cut by the end of the file at `pos`."""
        try:
            head, p = self._header(buf, pos)
            if head.get("op", b"\x00")[0] != 0x05 or head.get("compression") != b"none":
                return []
            body = buf[p + 4 :]
            return self._ros1_chunk(body, conns, pos)
        except _ChunkDamage as exc:
            return exc.messages
        except Exception:
            return []

    # -- MCAP
    def _mcap_messages(self) -> Iterator[RawMessage]:
        with open(self.path, "rb") as fh, _mapped(fh) as buf:
            if bytes(buf[:8]) != b"\x89MCAP0\r\n":
                self._stop("not an MCAP file (bad magic)", 0)
                return
            schemas: dict[int, tuple[str, str, str]] = {}
            channels: dict[int, tuple[str, str]] = {}
            pos = 8
            try:
                while pos < len(buf):
                    start = pos
                    op = buf[pos]
                    (n,) = struct.unpack("<Q", _take(buf, pos + 1, 8)[0])
                    rec, pos = _take(buf, pos + 9, n)
                    if op in (0x0F, 0x02):  # DataEnd, Footer: the data section is over
                        return
                    if op == 0x06:
                        t0, t1, _, _ = struct.unpack_from("<QQQI", rec, 0)
                        try:
                            out = self._mcap_chunk(rec, start, schemas, channels)
                        except _ChunkDamage as exc:  # skipped; the next record is read
                            self.skipped.append(SkippedChunk(start, t0, t1, str(exc)))
                            continue
                        yield from self._emit(out)
                    else:
                        msgs = self._mcap_record(op, rec, schemas, channels)
                        yield from self._emit(msgs)
                self._stop("the file ends before its data section does (no DataEnd)", pos)
            except _ChunkDamage as exc:
                yield from self._emit(exc.messages)
                self._stop(str(exc), exc.offset)
            except (_Short, ValueError, KeyError, struct.error, UnicodeDecodeError) as exc:
                yield from self._emit(self._mcap_partial_chunk(buf, start, schemas, channels))
                self._stop(f"record unreadable: {exc}", start)

    def _mcap_chunk(
        self, rec: memoryview, start: int, schemas: dict[int, Any], channels: dict[int, Any]
    ) -> list[RawMessage]:
        """The messages of one chunk record; _ChunkDamage if its CRC fails or it does not
        decompress or parse (nothing of it is taken then)."""
        from rosbags.rosbag2.storage_mcap import DECOMPRESSORS

        try:
            _t0, _t1, size, crc = struct.unpack_from("<QQQI", rec, 0)
            comp, p = _str(rec, 28)
            (clen,) = struct.unpack_from("<Q", rec, p)
            data, _ = _take(rec, p + 8, clen)
        except (_Short, struct.error, UnicodeDecodeError) as exc:
            raise _ChunkDamage(
                f"chunk at byte {start:,}: header unreadable ({exc})", start, []
            ) from None
        if comp not in DECOMPRESSORS:
            raise _ChunkDamage(f"chunk compression {comp!r} unknown", start, [])
        try:
            body = DECOMPRESSORS[comp](bytes(data), size)
        except Exception as exc:
            raise _ChunkDamage(
                f"chunk at byte {start:,} does not decompress ({exc})", start, []
            ) from None
        if len(body) != size:
            raise _ChunkDamage(f"chunk at byte {start:,}: size mismatch", start, [])
        if crc and crc32(body) != crc:
            self._mcap_definitions(memoryview(body), schemas, channels)
            raise _ChunkDamage(f"chunk at byte {start:,}: CRC mismatch (a flipped bit)", start, [])
        try:
            return self._mcap_records(memoryview(body), schemas, channels, start)
        except _ChunkDamage:  # none of its messages (its definitions are kept)
            raise _ChunkDamage(f"chunk at byte {start:,}: records unreadable", start, []) from None

    def _mcap_definitions(
        self, body: memoryview, schemas: dict[int, Any], channels: dict[int, Any]
    ) -> None:
        """The schema and channel records of a chunk that failed its CRC, as far as they read:
        writers put them in the chunk of a channel's first message, so the chunks after it
        need them (a flipped bit is most likely in a message's data, the bulk of a chunk)."""
        pos = 0
        with contextlib.suppress(Exception):
            while pos < len(body):
                op = body[pos]
                (n,) = struct.unpack("<Q", _take(body, pos + 1, 8)[0])
                rec, pos = _take(body, pos + 9, n)
                if op in (0x03, 0x04):
                    with contextlib.suppress(Exception):
                        self._mcap_record(op, rec, schemas, channels)

    def _mcap_partial_chunk(
        self, buf: memoryview, start: int, schemas: dict[int, Any], channels: dict[int, Any]
    ) -> list[RawMessage]:
        """The whole records of an uncompressed chunk cut by the end of the file."""
        try:
            if buf[start] != 0x06:
                return []
            rec = buf[start + 9 :]
            comp, p = _str(rec, 28)
            if comp:
                return []
            return self._mcap_records(rec[p + 8 :], schemas, channels, start)
        except _ChunkDamage as exc:
            return exc.messages
        except Exception:
            return []

    def _mcap_records(
        self, body: memoryview, schemas: dict[int, Any], channels: dict[int, Any], offset: int
    ) -> list[RawMessage]:
        out: list[RawMessage] = []
        pos = 0
        try:
            while pos < len(body):
                op = body[pos]
                (n,) = struct.unpack("<Q", _take(body, pos + 1, 8)[0])
                rec, pos = _take(body, pos + 9, n)
                out.extend(self._mcap_record(op, rec, schemas, channels))
        except (_Short, ValueError, KeyError, struct.error, UnicodeDecodeError) as exc:
            raise _ChunkDamage(f"chunk at byte {offset:,} unreadable: {exc}", offset, out) from None
        return out

    def _mcap_record(
        self, op: int, rec: memoryview, schemas: dict[int, Any], channels: dict[int, Any]
    ) -> list[RawMessage]:
        if op == 0x03:  # schema
            (sid,) = struct.unpack_from("<H", rec, 0)
            name, p = _str(rec, 2)
            enc, p = _str(rec, p)
            (n,) = struct.unpack_from("<I", rec, p)
            text = bytes(_take(rec, p + 4, n)[0]).decode("utf-8", "replace")
            schemas[sid] = (normalize_msgtype(name), enc, text)
        elif op == 0x04:  # channel
            cid, sid = struct.unpack_from("<HH", rec, 0)
            topic, p = _str(rec, 4)
            msgtype, enc, text = schemas.get(sid, ("", "", ""))
            self._register(msgtype, enc, text)
            channels[cid] = (topic, msgtype)
        elif op == 0x05:  # message
            cid, _seq, log_ns, _pub = struct.unpack_from("<HIQQ", rec, 0)
            if cid not in channels:
                raise KeyError(f"message on unknown channel {cid}")
            topic, msgtype = channels[cid]
            return [RawMessage(topic, msgtype, log_ns, bytes(rec[22:]))]
        return []

    # -- sqlite3
    def _db3_messages(self) -> Iterator[RawMessage]:
        with tempfile.TemporaryDirectory(prefix="arte-salvage-") as tmp:
            copy = Path(tmp) / "bag.db3"
            try:
                _page_trimmed_copy(self.path, copy)
                con = sqlite3.connect(f"file:{copy}?mode=ro", uri=True)
            except (OSError, sqlite3.Error, ValueError) as exc:
                self._stop(f"not a readable sqlite3 file ({exc})", None)
                return
            last_row: int | None = None
            try:
                topics: dict[int, tuple[str, str]] = {}
                defs: dict[str, tuple[str, str]] = {}
                tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master")}
                if "message_definitions" in tables:
                    for typ, enc, text in con.execute(
                        "SELECT topic_type, encoding, encoded_message_definition "
                        "FROM message_definitions"
                    ):
                        defs[normalize_msgtype(typ)] = (enc, text)
                for tid, name, typ in con.execute("SELECT id, name, type FROM topics"):
                    msgtype = normalize_msgtype(typ)
                    enc, text = defs.get(msgtype, ("", ""))
                    self._register(msgtype, enc, text)
                    topics[tid] = (name, msgtype)
                cur = con.execute("SELECT id, topic_id, timestamp, data FROM messages ORDER BY id")
                for rid, tid, ts, data in cur:  # row order: the order they were recorded
                    topic, msgtype = topics[tid]
                    last_row = int(rid)
                    self.read += 1
                    self.last_ns = int(ts)
                    yield RawMessage(topic, msgtype, int(ts), bytes(data))
                if _pages_missing(self.path):
                    self._stop("the file is cut (its last pages are missing)", None, last_row)
            except (sqlite3.Error, KeyError) as exc:
                self._stop(f"sqlite3: {exc}", None, last_row)
            finally:
                con.close()


CLOCK_BACK_S = 0.5
"""A topic's log time going back by more than this, in file order, is a clock jump (a bag's
log times are its recorder's clock: they only go back when that clock was stepped or the bag
joins two recordings). Writers interleave topics a little out of time order; one topic's own
messages come in time order."""


class ClockJump(NamedTuple):
    """Where a new clock segment starts: its index, the file-order index of its first
    message, and the log time before and after the jump (of the topic that jumped first)."""

    segment: int
    message: int
    from_ns: int
    to_ns: int

    @property
    def step_s(self) -> float:
        return (self.to_ns - self.from_ns) / 1e9


class ClockSplitter:
    """Cuts a bag's messages, fed in file order (`add(topic, log_time_ns)`), into clock
    segments: `segment_of[i]` is the segment of the i-th message fed (-1: a lone message off its
    topic's clock, dropped).

    Each topic keeps its own clock: a log time more than `back_s` before the topic's latest,
    or more than `forward_s` after both the topic's latest and its segment's latest (so a topic
    silent while the others go on is no jump), leaves the timeline. When the topic's next
    message continues from there, the topic has moved to the next segment (made by the first
    topic to get there; `jumps`); when it continues the old timeline, the message was a lone
    glitch (`glitches`). Topics that never jump stay in their segment."""

    def __init__(self, forward_s: float, back_s: float = CLOCK_BACK_S) -> None:
        self.back_ns = int(back_s * 1e9)
        self.forward_ns = int(forward_s * 1e9)
        self.segment_of: list[int] = []
        self.jumps: list[ClockJump] = []
        self.glitches = 0
        self._seg_max: list[int] = [-(2**63)]
        self._topic: dict[str, list[int]] = {}  # topic -> [segment, latest]
        self._held: dict[str, tuple[int, int]] = {}  # topic -> (message index, log time)

    @property
    def segments(self) -> int:
        return len(self._seg_max)

    def _on_clock(self, seg: int, latest: int, t: int) -> bool:
        if t < latest - self.back_ns:
            return False
        return not (t > latest + self.forward_ns and t > self._seg_max[seg] + self.forward_ns)

    def _take(self, topic: str, seg: int, t: int, index: int) -> None:
        st = self._topic[topic]
        st[0], st[1] = seg, max(st[1], t) if st[0] == seg else t
        self._seg_max[seg] = max(self._seg_max[seg], t)
        self.segment_of[index] = seg

    def add(self, topic: str, t: int) -> None:
        index = len(self.segment_of)
        st = self._topic.get(topic)
        if st is None:
            self._topic[topic] = [0, t]
            self.segment_of.append(0)
            self._take(topic, 0, t, index)
            return
        seg, latest = st
        self.segment_of.append(seg)
        held = self._held.pop(topic, None)
        if held is not None:
            h_index, h_t = held
            if h_t - self.back_ns <= t <= h_t + self.forward_ns:  # it goes on from there
                new = seg + 1
                if new == len(self._seg_max):
                    self._seg_max.append(-(2**63))
                    self.jumps.append(ClockJump(new, h_index, latest, h_t))
                self._take(topic, new, h_t, h_index)
                self._take(topic, new, t, index)
                return
            self.segment_of[h_index] = -1
            self.glitches += 1
        if self._on_clock(seg, latest, t):
            self._take(topic, seg, t, index)
        else:
            self._held[topic] = (index, t)

    def finish(self) -> None:
        """The end of the bag: a message still off its topic's clock is a glitch."""
        for h_index, _ in self._held.values():
            self.segment_of[h_index] = -1
            self.glitches += 1
        self._held.clear()


class _ChunkDamage(Exception):
    def __init__(self, detail: str, offset: int, messages: list[RawMessage]) -> None:
        super().__init__(detail)
        self.offset = offset
        self.messages = messages


def _str(rec: memoryview, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", rec, pos)
    raw, p = _take(rec, pos + 4, n)
    return bytes(raw).decode("utf-8"), p


@contextlib.contextmanager
def _mapped(fh: BinaryIO) -> Iterator[memoryview]:
    """The file's bytes without reading them all in (mmap; an empty file is empty)."""
    import mmap

    size = os.fstat(fh.fileno()).st_size
    if size == 0:
        yield memoryview(b"")
        return
    mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    view = memoryview(mm)
    try:
        yield view
    finally:
        view.release()
        with contextlib.suppress(BufferError):  # a view still held elsewhere: GC closes it
            mm.close()


def _db3_sizes(path: Path) -> tuple[int, int, int]:
    """(page size, pages the header claims, bytes in the file) of a sqlite3 file."""
    with open(path, "rb") as fh:
        head = fh.read(100)
    if len(head) < 100 or not head.startswith(b"SQLite format 3\x00"):
        raise ValueError("not a sqlite3 file")
    (page,) = struct.unpack(">H", head[16:18])
    page = 65536 if page == 1 else page
    (claimed,) = struct.unpack(">I", head[28:32])
    return page, claimed, os.path.getsize(path)


def _pages_missing(path: Path) -> bool:
    page, claimed, size = _db3_sizes(path)
    return claimed * page > size


def _page_trimmed_copy(src: Path, dst: Path) -> None:
    """Copy `src` to `dst` with the header's page count set to the whole pages present."""
    page, claimed, size = _db3_sizes(src)
    have = size // page
    with open(src, "rb") as fi, open(dst, "wb") as fo:
        shutil.copyfileobj(fi, fo)
        fo.truncate(have * page)
        if have < claimed:
            fo.seek(28)
            fo.write(struct.pack(">I", have))
