"""sensor_msgs/PointCloud2 of any layout to numpy points and back, vectorised, without ROS.

Duck-typed: a message is anything with the attributes ``height, width, fields, is_bigendian,
point_step, row_step, data, is_dense``, where ``data`` is ``bytes`` (rospy), a 1-d ``uint8``
numpy array (rosbags) or any buffer (contiguous or not), and each field has ``name, offset, datatype,
count``. The decoder builds one numpy structured dtype from the fields and views the buffer with
strides ``(row_step, point_step)``: rows may carry padding (``row_step > width * point_step``)
and clouds may be organised (``height > 1``), in either byte order.

A malformed message (short data, lying steps, unknown datatypes, absurd sizes, missing x/y/z)
raises :class:`PointCloud2Error` before any byte is read, so nothing is read past the buffer.
An empty cloud (``width == 0`` or ``height == 0``) is not an error: it decodes to no points.
:func:`safe_read_xyz` drops and counts instead of raising, for the live node and the bag reader.
"""

from __future__ import annotations

import itertools
import operator
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Literal, NamedTuple

import numpy as np

from arte.core.errors import InputError
from arte.core.types import F32

INT8 = 1
UINT8 = 2
INT16 = 3
UINT16 = 4
INT32 = 5
UINT32 = 6
FLOAT32 = 7
FLOAT64 = 8

# PointField datatype -> numpy type code (byte order added per message)
_CODES: dict[int, str] = {
    INT8: "i1",
    UINT8: "u1",
    INT16: "i2",
    UINT16: "u2",
    INT32: "i4",
    UINT32: "u4",
    FLOAT32: "f4",
    FLOAT64: "f8",
}
_DATATYPE_OF = {np.dtype(code): dt for dt, code in _CODES.items()}

MAX_POINTS = 50_000_000
"""Most points (height * width) a message may claim."""
MAX_STEP_BYTES = 1 << 30
"""Largest point_step or row_step accepted (1 GiB)."""

_XYZ = ("x", "y", "z")


class PointCloud2Error(InputError):
    """A PointCloud2 message is malformed; the message says what is wrong.

    Attributes:
        reason: a short keyword of the kind of fault (``short_data``, ``missing_field``,
            ``bad_field``, ``bad_size``, ``bad_step``, ``bad_data``, ``bad_message``), used by
            :func:`safe_read_xyz` to count drops.
    """

    def __init__(self, message: str, reason: str = "invalid") -> None:
        super().__init__(f"PointCloud2: {message}")
        self.reason = reason


class PointField(NamedTuple):
    """One field of a point: ``datatype`` is one of INT8 ... FLOAT64; ``count`` elements."""

    name: str
    offset: int
    datatype: int
    count: int = 1  # type: ignore[assignment]  # shadows tuple.count, as in ROS


class CloudLayout(NamedTuple):
    """The body of a PointCloud2 message (no header); `data` is ``height * row_step`` bytes."""

    height: int
    width: int
    fields: tuple[PointField, ...]
    is_bigendian: bool
    point_step: int
    row_step: int
    data: bytes
    is_dense: bool

    def message(self, cloud_cls: Any, field_cls: Any, **overrides: Any) -> Any:
        """A PointCloud2 of the class `cloud_cls` (rospy's or a rosbags typestore's), its fields
        of `field_cls`; `overrides` set other attributes or replace these (header, data)."""
        body: dict[str, Any] = {
            "height": self.height,
            "width": self.width,
            "fields": [
                field_cls(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
                for f in self.fields
            ],
            "is_bigendian": self.is_bigendian,
            "point_step": self.point_step,
            "row_step": self.row_step,
            "data": self.data,
            "is_dense": self.is_dense,
        }
        body.update(overrides)
        return cloud_cls(**body)


def _int(what: str, value: object, reason: str) -> int:
    if isinstance(value, bool):
        return int(value)
    try:
        return operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise PointCloud2Error(
            f"{what} must be an integer, got {type(value).__name__} {value!r:.40}", reason
        ) from None


def _attr(obj: object, name: str, what: str) -> Any:
    try:
        return getattr(obj, name)
    except AttributeError:
        raise PointCloud2Error(f"{what} has no attribute {name!r}", "bad_message") from None


def _check_field(field: object, point_step: int) -> PointField:
    """One field, validated against the point step: a known datatype, count >= 1, inside."""
    name = _attr(field, "name", "field")
    if not isinstance(name, str) or not name:
        raise PointCloud2Error(
            f"field name must be a non-empty string, got {name!r:.40}", "bad_field"
        )
    offset = _int(f"field {name!r} offset", _attr(field, "offset", "field"), "bad_field")
    datatype = _int(f"field {name!r} datatype", _attr(field, "datatype", "field"), "bad_field")
    count = _int(f"field {name!r} count", _attr(field, "count", "field"), "bad_field")
    if datatype not in _CODES:
        raise PointCloud2Error(
            f"field {name!r} has unknown datatype {datatype} (known: 1..8)", "bad_field"
        )
    if count <= 0:
        raise PointCloud2Error(f"field {name!r} has count {count}, must be >= 1", "bad_field")
    if offset < 0:
        raise PointCloud2Error(f"field {name!r} has negative offset {offset}", "bad_field")
    end = offset + count * np.dtype(_CODES[datatype]).itemsize
    if end > point_step:
        raise PointCloud2Error(
            f"field {name!r} ends at byte {end}, past point_step {point_step}", "bad_step"
        )
    return PointField(name, offset, datatype, count)


def _check_point_step(point_step: object) -> int:
    step = _int("point_step", point_step, "bad_size")
    if step <= 0 or step > MAX_STEP_BYTES:
        raise PointCloud2Error(
            f"point_step {step} is out of range (1 .. {MAX_STEP_BYTES})", "bad_size"
        )
    return step


def cloud_dtype(fields: Iterable[Any], point_step: int, big_endian: bool) -> np.dtype:
    """A numpy structured dtype of one point: the fields at their offsets, itemsize point_step.

    Fields with ``count > 1`` become subarrays of shape ``(count,)``. Raises PointCloud2Error
    for an unknown datatype, a count <= 0, a field outside ``[0, point_step)``, two fields
    that overlap, or a duplicate name.
    """
    step = _check_point_step(point_step)
    checked = [_check_field(f, step) for f in _iter_fields(fields)]
    names = [f.name for f in checked]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise PointCloud2Error(f"duplicate field names {dup}", "bad_field")
    order: Literal["<", ">"] = ">" if big_endian else "<"
    formats: list[Any] = []
    spans = []
    for f in checked:
        base = np.dtype(_CODES[f.datatype]).newbyteorder(order)
        formats.append(base if f.count == 1 else (base, (f.count,)))
        spans.append((f.offset, f.offset + f.count * base.itemsize, f.name))
    spans.sort()
    for (_, end, a), (start, _, b) in itertools.pairwise(spans):
        if start < end:
            raise PointCloud2Error(f"fields {a!r} and {b!r} overlap", "bad_field")
    return np.dtype(
        {
            "names": names,
            "formats": formats,
            "offsets": [f.offset for f in checked],
            "itemsize": step,
        }
    )


def _iter_fields(fields: object) -> list[Any]:
    if isinstance(fields, str | bytes) or not isinstance(fields, Iterable):
        raise PointCloud2Error(
            f"fields must be a sequence of PointField, got {type(fields).__name__}", "bad_message"
        )
    return list(fields)


def _buffer(data: object) -> np.ndarray:
    """The message's data as a 1-d uint8 array, without a copy where it can be avoided.

    A numpy array must be 1-d uint8 (a strided one is copied). Any other object of the
    buffer protocol is taken as its bytes in logical (C) order (bytes, bytearray, memoryview
    of any format and shape, array.array, mmap); a non-contiguous one (a strided memoryview)
    is copied into a contiguous buffer first."""
    if isinstance(data, np.ndarray):
        if data.ndim != 1 or data.dtype != np.uint8:
            raise PointCloud2Error(
                f"data must be a 1-d uint8 array, got {data.dtype} of shape {data.shape}",
                "bad_data",
            )
        return data if data.flags.c_contiguous else np.ascontiguousarray(data)
    if isinstance(data, list | tuple):
        try:
            return np.asarray(data, dtype=np.uint8).reshape(-1)
        except (ValueError, TypeError, OverflowError):
            raise PointCloud2Error(
                "data is a sequence but not of bytes 0..255", "bad_data"
            ) from None
    try:
        view = memoryview(data)  # type: ignore[arg-type]
    except ValueError as e:  # a released memoryview
        raise PointCloud2Error(f"data is not a readable byte buffer ({e})", "bad_data") from None
    except TypeError:
        raise PointCloud2Error(
            f"data must be bytes, a uint8 array or a buffer, got {type(data).__name__}",
            "bad_data",
        ) from None
    try:
        if view.c_contiguous:
            return np.frombuffer(view.cast("B") if view.ndim else view.tobytes(), np.uint8)
        # strided or Fortran-ordered: one copy, in the buffer's logical order
        return np.frombuffer(view.tobytes(), np.uint8)
    except (ValueError, TypeError, BufferError) as e:
        raise PointCloud2Error(f"data is not a readable byte buffer ({e})", "bad_data") from None


class _View(NamedTuple):
    points: np.ndarray  # (height, width) structured view of the buffer, the requested fields
    height: int
    width: int
    buffer: np.ndarray | None = None  # the validated uint8 buffer (None when empty)


def _view(msg: object, names: Sequence[str]) -> _View:
    """Validate the message and view its buffer as (height, width) points of `names`."""
    height = _int("height", _attr(msg, "height", "message"), "bad_size")
    width = _int("width", _attr(msg, "width", "message"), "bad_size")
    if height < 0 or width < 0:
        raise PointCloud2Error(f"height {height} and width {width} must be >= 0", "bad_size")
    if height * width > MAX_POINTS or max(height, width) > MAX_POINTS:
        raise PointCloud2Error(
            f"height {height} x width {width} is over {MAX_POINTS:,} points", "bad_size"
        )
    if height == 0 or width == 0:
        return _View(np.empty((height, width), dtype=np.dtype([])), height, width)
    point_step = _check_point_step(_attr(msg, "point_step", "message"))
    row_step = _int("row_step", _attr(msg, "row_step", "message"), "bad_size")
    if row_step < 0 or row_step > MAX_STEP_BYTES:
        raise PointCloud2Error(
            f"row_step {row_step} is out of range (0 .. {MAX_STEP_BYTES})", "bad_size"
        )
    if row_step < width * point_step:
        raise PointCloud2Error(
            f"row_step {row_step} is less than width*point_step = {width}*{point_step}",
            "bad_step",
        )
    big_endian = bool(_attr(msg, "is_bigendian", "message"))
    fields = [_check_field(f, point_step) for f in _iter_fields(_attr(msg, "fields", "message"))]
    by_name: dict[str, PointField] = {}
    for f in fields:
        by_name.setdefault(f.name, f)
    missing = [n for n in names if n not in by_name]
    if missing:
        raise PointCloud2Error(f"no field {missing} (fields: {sorted(by_name)})", "missing_field")
    wanted = list(dict.fromkeys(names))
    for n in wanted:
        if sum(f.name == n for f in fields) > 1:
            raise PointCloud2Error(f"field {n!r} appears more than once", "bad_field")
    dtype = cloud_dtype([by_name[n] for n in wanted], point_step, big_endian)
    buf = _buffer(_attr(msg, "data", "message"))
    need = (height - 1) * row_step + width * point_step
    if buf.size < need:
        raise PointCloud2Error(
            f"data has {buf.size} bytes, height*row_step needs {need}"
            f" (height {height}, row_step {row_step}, width {width}, point_step {point_step})",
            "short_data",
        )
    points = np.ndarray(
        shape=(height, width), dtype=dtype, buffer=buf, strides=(row_step, point_step)
    )
    return _View(points, height, width, buf)


def _columns(view: _View, names: Sequence[str]) -> F32:
    """(height * width, len(names)) float32 of the named scalar fields.

    Fields of one type at evenly spaced offsets (x, y, z at 0, 4, 8 in most drivers) are one
    strided view of the buffer, cast in one pass; others are cast field by field.
    """
    k = len(names)
    if not view.points.size:
        return np.empty((0, k), dtype=np.float32)
    fields: Mapping[str, Any] = view.points.dtype.fields or {}
    parts: list[tuple[np.dtype, int]] = [(fields[n][0], int(fields[n][1])) for n in names]
    for n, (dt, _) in zip(names, parts, strict=True):
        if dt.shape:
            raise PointCloud2Error(
                f"field {n!r} has count {dt.shape[0]}; read it with read_fields", "bad_field"
            )
    base, first = parts[0]
    spacing = parts[1][1] - first if k > 1 else base.itemsize
    uniform = spacing > 0 and all(
        dt == base and off == first + j * spacing for j, (dt, off) in enumerate(parts)
    )
    with np.errstate(over="ignore", invalid="ignore"):
        if uniform and view.buffer is not None:
            strided = np.ndarray(
                shape=(view.height, view.width, k),
                dtype=base,
                buffer=view.buffer,
                offset=first,
                strides=(view.points.strides[0], view.points.strides[1], spacing),
            )
            out = np.array(strided, dtype=np.float32, order="C")
        else:
            out = np.empty((view.height, view.width, k), dtype=np.float32)
            for j, n in enumerate(names):
                out[:, :, j] = view.points[n]
    return out.reshape(-1, k)


def _finite_rows(out: F32) -> F32:
    """The rows of `out` (N, k) whose values are all finite (`out` itself when all are)."""
    keep = np.isfinite(out[:, 0])
    for j in range(1, out.shape[1]):
        keep &= np.isfinite(out[:, j])
    if keep.all():
        return out
    rows = np.ascontiguousarray(out).view(np.dtype((np.void, out.shape[1] * 4))).reshape(-1)
    return rows[keep].view(np.float32).reshape(-1, out.shape[1])


def read_points(msg: object, fields: Sequence[str] = _XYZ, skip_nans: bool = True) -> F32:
    """The named fields of every point as (N, len(fields)) float32, row by row.

    Every named field must exist with count 1; integer and float64 fields are converted to
    float32 (a float64 beyond float32's range becomes inf). With `skip_nans`, points with any
    non-finite value among `fields` are dropped. Raises PointCloud2Error on a malformed message.
    """
    if isinstance(fields, str):
        fields = (fields,)
    names = list(fields)
    if not names:
        raise PointCloud2Error("read_points needs at least one field name", "bad_field")
    view = _view(msg, names)
    out = _columns(view, names)
    return _finite_rows(out) if skip_nans and out.size else out


def read_xyz(msg: object) -> F32:
    """(N, 3) float32 x, y, z of every point whose three coordinates are finite."""
    return read_points(msg, _XYZ, skip_nans=True)


def read_fields(
    msg: object, names: Sequence[str], finite_xyz: bool = False
) -> dict[str, np.ndarray]:
    """Extra fields (intensity, ring, time, ...) in their own dtype, native byte order.

    Each array is (N,) or (N, count) for a field with count > 1, points in row order. With
    `finite_xyz`, only the points :func:`read_xyz` keeps, so the arrays line up with it (the
    message must then have x, y, z).
    """
    if isinstance(names, str):
        names = (names,)
    names = list(names)
    view = _view(msg, [*names, *_XYZ] if finite_xyz else names)
    keep: np.ndarray | None = None
    if finite_xyz and view.points.size:
        xyz = _columns(view, _XYZ)
        finite = np.isfinite(xyz[:, 0]) & np.isfinite(xyz[:, 1]) & np.isfinite(xyz[:, 2])
        keep = None if finite.all() else finite
    out: dict[str, np.ndarray] = {}
    for n in dict.fromkeys(names):
        if not view.points.size:
            out[n] = _declared_empty(msg, n)
            continue
        col = view.points[n]
        flat = col.reshape(view.height * view.width, *col.shape[2:])
        flat = flat.astype(flat.dtype.newbyteorder("="), copy=True)
        out[n] = flat if keep is None else flat[keep]
    return out


def _declared_empty(msg: object, name: str) -> np.ndarray:
    """No values of field `name` of an empty cloud: its declared dtype if it has a usable one."""
    try:
        for f in _iter_fields(getattr(msg, "fields", ())):
            if getattr(f, "name", None) == name:
                checked = _check_field(f, MAX_STEP_BYTES)
                shape = () if checked.count == 1 else (checked.count,)
                return np.empty((0, *shape), dtype=np.dtype(_CODES[checked.datatype]))
    except PointCloud2Error:
        pass
    return np.empty((0,), dtype=np.float32)


def safe_read_xyz(msg: object, counter: Counter[str] | None = None) -> F32 | None:
    """:func:`read_xyz`, but a malformed message gives None and counts
    ``counter[f"pointcloud2_{reason}"] += 1`` (reason: see PointCloud2Error) instead of raising."""
    try:
        return read_xyz(msg)
    except PointCloud2Error as e:
        if counter is not None:
            counter[f"pointcloud2_{e.reason}"] += 1
        return None


def encode_points(
    points: np.ndarray,
    extra: Mapping[str, np.ndarray] | None = None,
    big_endian: bool = False,
    height: int = 1,
    row_padding: int = 0,
) -> CloudLayout:
    """A PointCloud2 body of `points` (N, 3) float32 as fields x, y, z (FLOAT32), then `extra`.

    `extra` maps a name to an (N,) or (N, count) array of a PointField type (int8 ... float64),
    packed after z in the mapping's order, no alignment. The cloud is organised as `height`
    rows of N / height points; each row ends with `row_padding` zero bytes. ``is_dense`` is
    True when every x, y, z is finite.
    """
    if not isinstance(points, np.ndarray) or points.ndim != 2 or points.shape[1] != 3:
        raise PointCloud2Error(
            f"points must be an (N, 3) array, got {getattr(points, 'shape', type(points))}",
            "bad_data",
        )
    if points.dtype != np.float32:
        raise PointCloud2Error(f"points must be float32, got {points.dtype}", "bad_data")
    n = points.shape[0]
    height = _int("height", height, "bad_size")
    row_padding = _int("row_padding", row_padding, "bad_size")
    if height < 1 or row_padding < 0:
        raise PointCloud2Error(
            f"height {height} must be >= 1 and row_padding {row_padding} >= 0", "bad_size"
        )
    if n % height:
        raise PointCloud2Error(f"{n} points do not fill {height} rows", "bad_size")
    width = n // height
    columns: list[tuple[str, np.ndarray]] = [(c, points[:, i]) for i, c in enumerate(_XYZ)]
    for name, values in (extra or {}).items():
        arr = np.asarray(values)
        if not isinstance(name, str) or not name or name in _XYZ:
            raise PointCloud2Error(f"extra field name {name!r} is empty or x/y/z", "bad_field")
        if arr.dtype not in _DATATYPE_OF or arr.ndim not in (1, 2) or arr.shape[0] != n:
            raise PointCloud2Error(
                f"extra {name!r} must be (N,) or (N, count) of int8..float64 with N = {n},"
                f" got {arr.dtype} {arr.shape}",
                "bad_field",
            )
        if arr.ndim == 2 and arr.shape[1] < 1:
            raise PointCloud2Error(f"extra {name!r} has count 0", "bad_field")
        columns.append((name, arr))
    fields = []
    offset = 0
    for name, arr in columns:
        count = 1 if arr.ndim == 1 else arr.shape[1]
        fields.append(PointField(name, offset, _DATATYPE_OF[arr.dtype], count))
        offset += arr.dtype.itemsize * count
    point_step = offset
    row_step = width * point_step + row_padding
    dtype = cloud_dtype(fields, point_step, big_endian)
    buf = bytearray(height * row_step)
    if width:
        view = np.ndarray(
            shape=(height, width), dtype=dtype, buffer=buf, strides=(row_step, point_step)
        )
        for name, arr in columns:
            view[name] = arr.reshape(height, width, *arr.shape[1:])
    return CloudLayout(
        height=height,
        width=width,
        fields=tuple(fields),
        is_bigendian=bool(big_endian),
        point_step=point_step,
        row_step=row_step,
        data=bytes(buf),
        is_dense=bool(np.isfinite(points).all()),
    )
