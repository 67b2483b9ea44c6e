"""arte.io.pointcloud2: hand-written layouts, rosbags and rospy messages, and property tests over
generated layouts and corruptions against a `struct` oracle (the way sensor_msgs reads them)."""

from __future__ import annotations

import struct
import sys
from collections import Counter
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from arte.core.errors import InputError
from arte.io import pointcloud2 as pc
from arte.io.pointcloud2 import (
    FLOAT32,
    FLOAT64,
    INT8,
    UINT16,
    CloudLayout,
    PointCloud2Error,
    PointField,
    cloud_dtype,
    encode_points,
    read_fields,
    read_points,
    read_xyz,
    safe_read_xyz,
)

_STRUCT = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 8: "d"}
_XYZ = ("x", "y", "z")
_SIZE = {k: struct.calcsize(v) for k, v in _STRUCT.items()}


def msg_of(layout: CloudLayout, **changes: Any) -> SimpleNamespace:
    """A duck-typed message (any object with the attributes) from a layout."""
    return SimpleNamespace(**{**layout._asdict(), **changes})


def oracle(msg: Any, names: tuple[str, ...], skip_nans: bool) -> np.ndarray:
    """Per point and field with struct.unpack_from on bytes(data), like sensor_msgs.point_cloud2
    (no validation: struct raises where a read would leave the buffer)."""
    if msg.height == 0 or msg.width == 0:
        return np.empty((0, len(names)), np.float32)
    data = bytes(msg.data)
    fields = {f.name: f for f in msg.fields}
    order = ">" if msg.is_bigendian else "<"
    unpack = [
        (struct.Struct(order + _STRUCT[fields[n].datatype]).unpack_from, fields[n].offset)
        for n in names
    ]
    rows = []
    for v in range(msg.height):
        for u in range(msg.width):
            base = v * msg.row_step + u * msg.point_step
            rows.append([fn(data, base + off)[0] for fn, off in unpack])
    # through float64, exact for every PointField type, so one rounding to float32
    with np.errstate(over="ignore", invalid="ignore"):  # signalling NaNs of random bytes
        out = np.array(rows, dtype=np.float64).astype(np.float32)
    if skip_nans:
        out = out[np.isfinite(out).all(axis=1)]
    return out


# ---------------------------------------------------------------- hand-written layouts


def test_xyz_float32_little_endian():
    pts = np.arange(30, dtype=np.float32).reshape(10, 3)
    lay = encode_points(pts)
    assert lay.point_step == 12 and lay.row_step == 120 and len(lay.data) == 120
    assert lay.fields == (
        PointField("x", 0, FLOAT32),
        PointField("y", 4, FLOAT32),
        PointField("z", 8, FLOAT32),
    )
    assert lay.is_dense and not lay.is_bigendian
    got = read_xyz(lay)
    assert got.dtype == np.float32 and got.shape == (10, 3)
    np.testing.assert_array_equal(got, pts)
    # the bytes are plain little-endian float32, as ROS writes them
    assert lay.data == pts.astype("<f4").tobytes()


def _ouster_like() -> tuple[SimpleNamespace, np.ndarray, dict[str, np.ndarray]]:
    """x y z at 0 4 8, 4 pad bytes, intensity f32 at 16, ring u16 at 20, 1 pad, time f32 at
    23 (odd), point_step 31, 5 bytes of padding per row; 2 rows of 3."""
    rng = np.random.default_rng(0)
    h, w, ps, rs = 2, 3, 31, 3 * 31 + 5
    pts = rng.normal(size=(h * w, 3)).astype(np.float32)
    inten = rng.uniform(0, 100, h * w).astype(np.float32)
    ring = np.arange(h * w, dtype=np.uint16) + 60000
    t = rng.uniform(0, 0.1, h * w).astype(np.float32)
    data = bytearray(b"\xee" * (h * rs))
    for i in range(h * w):
        base = (i // w) * rs + (i % w) * ps
        struct.pack_into("<fff", data, base, *pts[i])
        struct.pack_into("<f", data, base + 16, inten[i])
        struct.pack_into("<H", data, base + 20, ring[i])
        struct.pack_into("<f", data, base + 23, t[i])
    fields = [
        PointField("time", 23, FLOAT32),
        PointField("x", 0, FLOAT32),
        PointField("ring", 20, UINT16),
        PointField("y", 4, FLOAT32),
        PointField("z", 8, FLOAT32),
        PointField("intensity", 16, FLOAT32),
    ]
    msg = SimpleNamespace(
        height=h,
        width=w,
        fields=fields,
        is_bigendian=False,
        point_step=ps,
        row_step=rs,
        data=bytes(data),
        is_dense=True,
    )
    return msg, pts, {"intensity": inten, "ring": ring, "time": t}


def test_xyzi_ring_time_at_odd_offsets_with_padding():
    msg, pts, extra = _ouster_like()
    np.testing.assert_array_equal(read_xyz(msg), pts)
    got = read_fields(msg, ["intensity", "ring", "time"])
    assert got["ring"].dtype == np.uint16 and got["time"].dtype == np.float32
    for k, v in extra.items():
        np.testing.assert_array_equal(got[k], v)
    both = read_points(msg, ("ring", "x"), skip_nans=False)
    np.testing.assert_array_equal(both[:, 0], extra["ring"].astype(np.float32))
    np.testing.assert_array_equal(both[:, 1], pts[:, 0])


def test_big_endian():
    pts = np.random.default_rng(1).normal(size=(8, 3)).astype(np.float32)
    lay = encode_points(pts, {"ring": np.arange(8, dtype=np.uint16)}, big_endian=True)
    assert lay.data[:4] == struct.pack(">f", pts[0, 0])
    np.testing.assert_array_equal(read_xyz(lay), pts)
    ring = read_fields(lay, ["ring"])["ring"]
    assert ring.dtype.byteorder in ("=", "|") and ring.tolist() == list(range(8))
    np.testing.assert_array_equal(read_xyz(lay), oracle(lay, ("x", "y", "z"), True))


def test_float64_xyz_converted_to_float32():
    xyz = np.random.default_rng(2).normal(size=(5, 3)) * 1e3
    data = xyz.astype(">f8").tobytes()
    fields = [PointField(c, 8 * i, FLOAT64) for i, c in enumerate("xyz")]
    msg = SimpleNamespace(
        height=1,
        width=5,
        fields=fields,
        is_bigendian=True,
        point_step=24,
        row_step=120,
        data=data,
        is_dense=True,
    )
    got = read_xyz(msg)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, xyz.astype(np.float32))


def test_organised_16x1024_with_row_padding():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(16 * 1024, 3)).astype(np.float32)
    extra = {
        "intensity": rng.uniform(0, 1, len(pts)).astype(np.float32),
        "ring": np.repeat(np.arange(16, dtype=np.uint16), 1024),
        "time": np.tile(np.linspace(0, 0.1, 1024, dtype=np.float32), 16),
    }
    lay = encode_points(pts, extra, height=16, row_padding=12)
    assert (lay.height, lay.width, lay.point_step) == (16, 1024, 22)
    assert lay.row_step == 1024 * 22 + 12 and len(lay.data) == 16 * lay.row_step
    np.testing.assert_array_equal(read_xyz(lay), pts)
    got = read_fields(lay, ["ring", "time"])
    np.testing.assert_array_equal(got["ring"], extra["ring"])
    np.testing.assert_array_equal(got["time"], extra["time"])
    # the last row may end without its padding (only what is read must be there)
    short = msg_of(lay, data=lay.data[:-12])
    np.testing.assert_array_equal(read_xyz(short), pts)


def test_nan_points_dropped_and_fields_line_up():
    pts = np.arange(18, dtype=np.float32).reshape(6, 3)
    pts[1, 0] = np.nan
    pts[4, 2] = np.inf
    ring = np.arange(6, dtype=np.uint16)
    lay = encode_points(pts, {"ring": ring})
    assert not lay.is_dense
    np.testing.assert_array_equal(read_xyz(lay), pts[[0, 2, 3, 5]])
    assert read_points(lay, skip_nans=False).shape == (6, 3)
    assert read_fields(lay, ["ring"], finite_xyz=True)["ring"].tolist() == [0, 2, 3, 5]
    assert read_fields(lay, ["ring"])["ring"].tolist() == list(range(6))


def test_subarray_fields():
    pts = np.zeros((4, 3), np.float32)
    rgb = np.arange(12, dtype=np.uint8).reshape(4, 3)
    lay = encode_points(pts, {"rgb": rgb})
    assert lay.fields[-1] == PointField("rgb", 12, 2, 3)
    dt = cloud_dtype(lay.fields, lay.point_step, False)
    assert dt.itemsize == 15 and dt["rgb"].shape == (3,)
    np.testing.assert_array_equal(read_fields(lay, ["rgb"])["rgb"], rgb)
    with pytest.raises(PointCloud2Error, match="count 3"):
        read_points(lay, ("x", "rgb"))


def test_cloud_dtype_checks():
    ok = [PointField("x", 0, FLOAT32), PointField("i", 4, INT8)]
    assert cloud_dtype(ok, 8, False).itemsize == 8
    for fields, step, what in [
        ([PointField("x", 0, 9)], 4, "unknown datatype"),
        ([PointField("x", 0, FLOAT32, 0)], 4, "count 0"),
        ([PointField("x", 0, FLOAT32), PointField("y", 2, FLOAT32)], 8, "overlap"),
        ([PointField("x", 0, FLOAT32), PointField("x", 4, FLOAT32)], 8, "duplicate"),
        ([PointField("x", 6, FLOAT32)], 8, "past point_step"),
        ([PointField("x", -1, FLOAT32)], 8, "negative offset"),
        (ok, 0, "point_step 0"),
    ]:
        with pytest.raises(PointCloud2Error, match=what):
            cloud_dtype(fields, step, False)


def test_empty_cloud_is_no_points_not_an_error():
    lay = encode_points(np.zeros((0, 3), np.float32))
    assert read_xyz(lay).shape == (0, 3)
    assert read_xyz(msg_of(lay, height=0, width=5)).shape == (0, 3)
    assert read_xyz(msg_of(lay, width=0, point_step=0, fields=[], data=b"")).shape == (0, 3)
    assert read_points(lay, ("x",)).shape == (0, 1)


def test_malformed_messages_raise_what_is_wrong():
    lay = encode_points(np.ones((64, 3), np.float32), height=4)
    cases = [
        (dict(data=lay.data[:100]), "data has 100 bytes", "short_data"),
        (dict(fields=lay.fields[1:]), "no field", "missing_field"),
        (dict(height=10_000, width=10_000), "50,000,000", "bad_size"),
        (dict(point_step=2**31), "point_step", "bad_size"),
        (dict(row_step=2**31), "row_step", "bad_size"),
        (dict(width=-1), "must be >= 0", "bad_size"),
        (dict(point_step=8), "past point_step", "bad_step"),
        (dict(row_step=100), "less than width", "bad_step"),
        (dict(fields=[*lay.fields[:2], PointField("z", 8, 11)]), "unknown datatype", "bad_field"),
        (dict(fields=[*lay.fields[:2], PointField("z", 8, 7, -2)]), "count -2", "bad_field"),
        (dict(data="not bytes"), "data must be", "bad_data"),
        (dict(data=np.zeros(len(lay.data), np.float32)), "uint8", "bad_data"),
        (dict(width=1.5), "integer", "bad_size"),
        (dict(fields=None), "fields must be", "bad_message"),
    ]
    for change, what, reason in cases:
        msg = msg_of(lay, **change)
        with pytest.raises(PointCloud2Error, match=what) as e:
            read_xyz(msg)
        assert e.value.reason == reason
        assert str(e.value).startswith("PointCloud2: ")
        assert isinstance(e.value, InputError)
        counter: Counter[str] = Counter()
        assert safe_read_xyz(msg, counter) is None
        assert counter == Counter({f"pointcloud2_{reason}": 1})
    with pytest.raises(PointCloud2Error, match="at least one field"):
        read_points(lay, ())
    with pytest.raises(PointCloud2Error, match="no field"):
        read_fields(lay, ["ring"])
    with pytest.raises(PointCloud2Error, match="no attribute 'row_step'"):
        read_xyz(SimpleNamespace(**{k: v for k, v in lay._asdict().items() if k != "row_step"}))
    assert safe_read_xyz(lay) is not None and len(safe_read_xyz(lay)) == 64  # type: ignore[arg-type]


def test_encode_points_rejects_bad_input():
    pts = np.zeros((6, 3), np.float32)
    for args, kwargs in [
        ((np.zeros((6, 3)),), {}),
        ((np.zeros((6, 2), np.float32),), {}),
        ((pts,), {"height": 4}),
        ((pts,), {"height": 0}),
        ((pts,), {"row_padding": -1}),
        ((pts, {"x": np.zeros(6, np.float32)}), {}),
        ((pts, {"b": np.zeros(6, bool)}), {}),
        ((pts, {"i": np.zeros(5, np.float32)}), {}),
    ]:
        with pytest.raises(PointCloud2Error):
            encode_points(*args, **kwargs)


# ---------------------------------------------------------------- rosbags


def test_rosbags_message_decodes_and_round_trips():
    typesys = pytest.importorskip("rosbags.typesys")
    ts = typesys.get_typestore(typesys.Stores.ROS1_NOETIC)
    cloud_t = ts.types["sensor_msgs/msg/PointCloud2"]
    field_t = ts.types["sensor_msgs/msg/PointField"]
    header_t = ts.types["std_msgs/msg/Header"]
    time_t = ts.types["builtin_interfaces/msg/Time"]
    msg, pts, extra = _ouster_like()
    ros = cloud_t(
        header=header_t(seq=7, stamp=time_t(sec=12, nanosec=345), frame_id="lidar"),
        height=msg.height,
        width=msg.width,
        fields=[
            field_t(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
            for f in msg.fields
        ],
        is_bigendian=msg.is_bigendian,
        point_step=msg.point_step,
        row_step=msg.row_step,
        data=np.frombuffer(msg.data, dtype=np.uint8),
        is_dense=True,
    )
    np.testing.assert_array_equal(read_xyz(ros), pts)
    raw = ts.serialize_ros1(ros, cloud_t.__msgtype__)
    back = ts.deserialize_ros1(raw, cloud_t.__msgtype__)
    assert isinstance(back.data, np.ndarray) and back.data.dtype == np.uint8
    np.testing.assert_array_equal(read_xyz(back), pts)
    np.testing.assert_array_equal(read_fields(back, ["ring"])["ring"], extra["ring"])


# ---------------------------------------------------------------- rospy / sensor_msgs


def _sensor_msgs() -> Any:
    if "/usr/lib/python3/dist-packages" not in sys.path:
        sys.path.append("/usr/lib/python3/dist-packages")
    return pytest.importorskip("sensor_msgs.point_cloud2")


def test_read_xyz_equals_sensor_msgs_read_points():
    pc2 = _sensor_msgs()
    from sensor_msgs.msg import PointCloud2 as RosCloud
    from sensor_msgs.msg import PointField as RosField

    rng = np.random.default_rng(4)
    pts = rng.normal(size=(4 * 50, 3)).astype(np.float32)
    pts[rng.random(len(pts)) < 0.1, rng.integers(0, 3)] = np.nan
    extra = {
        "intensity": rng.random(len(pts)).astype(np.float32),
        "ring": np.arange(200, dtype=np.uint16),
    }
    for big in (False, True):
        lay = encode_points(pts, extra, big_endian=big, height=4, row_padding=6)
        msg = lay.message(RosCloud, RosField)
        ref = np.array(
            list(pc2.read_points(msg, field_names=("x", "y", "z"), skip_nans=True)),
            dtype=np.float32,
        )
        got = read_xyz(msg)
        assert got.shape == ref.shape and len(got) < len(pts)
        np.testing.assert_array_equal(got, ref)


# ---------------------------------------------------------------- property tests


_EXTRAS = ("intensity", "ring", "time", "t", "ambient", "rgb")


def _values(rng: np.random.Generator, datatype: int, n: int) -> np.ndarray:
    """n random values of a datatype: floats of many magnitudes with NaN and inf now and then
    (float64 ones also beyond float32's range), integers over the whole range."""
    code = _STRUCT[datatype]
    if code in "fd":
        v = rng.normal(size=n) * 10.0 ** rng.integers(-3, 6 if code == "f" else 42, size=n)
        r = rng.random(n)
        v[r < 0.06] = np.inf * np.sign(rng.normal())
        v[r < 0.04] = np.nan
        return v.astype(np.float32 if code == "f" else np.float64)
    info = np.iinfo(np.dtype(code))
    return rng.integers(info.min, info.max, size=n, endpoint=True, dtype=np.dtype(code))


def random_layout(
    rng: np.random.Generator, height: int, width: int, big: bool, as_array: bool
) -> tuple[SimpleNamespace, tuple[str, ...]]:
    """A random valid layout: x, y, z (float32 or float64, now and then an integer type) and up
    to 4 extras of random datatypes and counts, in a shuffled order with random gaps, tail and
    row padding; the data is random bytes overwritten value by value with struct. Returned
    with the names to read: x, y, z and the scalar extras, shuffled."""
    extras = list(rng.choice(_EXTRAS, size=int(rng.integers(0, 5)), replace=False))
    names = ["x", "y", "z", *extras]
    driver_like = rng.random() < 0.4  # x, y, z first, one type, evenly spaced (0, 4, 8 ...)
    specs = {}
    common = int(rng.choice([7, 7, 8]))
    for n in names:
        if n in _XYZ:
            dt = int(rng.integers(1, 9)) if rng.random() < 0.1 else int(rng.choice([7, 7, 8]))
            specs[n] = (common if driver_like else dt, 1)
        else:
            specs[n] = (int(rng.integers(1, 9)), int(rng.integers(1, 4)))
    order_names = [str(n) for n in rng.permutation(names)]
    gap = int(rng.integers(0, 6))
    if driver_like:
        order_names = ["x", "y", "z", *(n for n in order_names if n not in _XYZ)]
    fields, offset = [], 0
    for n in order_names:
        offset += gap if driver_like and n in ("y", "z") else int(rng.integers(0, 6))
        dt, count = specs[n]
        fields.append(PointField(n, offset, dt, count))
        offset += _SIZE[dt] * count
    point_step = offset + int(rng.integers(0, 8))
    row_step = width * point_step + int(rng.integers(0, 10))
    data = bytearray(rng.integers(0, 256, height * row_step, dtype=np.uint8).tobytes())
    order = ">" if big else "<"
    n_points = height * width
    for f in fields if n_points else ():  # written through strided views, read back by the oracle
        dtype = np.dtype(_STRUCT[f.datatype]).newbyteorder(order)
        view = np.ndarray(
            (height, width, f.count),
            dtype=dtype,
            buffer=data,
            offset=f.offset,
            strides=(row_step, point_step, dtype.itemsize),
        )
        with np.errstate(over="ignore", invalid="ignore"):
            view[...] = np.asarray(_values(rng, f.datatype, n_points * f.count)).reshape(view.shape)
    buf: Any = bytes(data)
    if as_array:  # as rosbags gives it: a uint8 view into a larger buffer
        big_buf = np.full(len(data) + 16, 0x7F, dtype=np.uint8)
        big_buf[: len(data)] = np.frombuffer(buf, np.uint8)
        buf = big_buf[: len(data)]
    msg = SimpleNamespace(
        height=height,
        width=width,
        fields=fields,
        is_bigendian=big,
        point_step=point_step,
        row_step=row_step,
        data=buf,
        is_dense=False,
    )
    scalar = [n for n in names if specs[n][1] == 1]
    return msg, tuple(str(n) for n in rng.permutation(scalar))


# Hypothesis draws the shape, the byte order and a seed; the seed draws the rest (few draws
# per example keep 1,000 examples within seconds).
def _layouts(least: int) -> st.SearchStrategy[tuple[SimpleNamespace, tuple[str, ...]]]:
    return st.builds(
        lambda h, w, big, arr, seed: random_layout(np.random.default_rng(seed), h, w, big, arr),
        st.integers(least, 8),
        st.integers(least, 8),
        st.booleans(),
        st.booleans(),
        st.integers(0, 2**32 - 1),
    )


layouts = _layouts(0)


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layouts, st.booleans())
def test_generated_layouts_decode_exactly(case, skip_nans):
    msg, names = case
    got = read_points(msg, names, skip_nans=skip_nans)
    want = oracle(msg, names, skip_nans)
    assert got.dtype == np.float32 and got.shape == want.shape
    np.testing.assert_array_equal(got, want)
    xyz = read_xyz(msg)
    np.testing.assert_array_equal(xyz, oracle(msg, ("x", "y", "z"), True))
    extras = [f.name for f in msg.fields if f.name not in _XYZ]
    fields = read_fields(msg, extras, finite_xyz=True)
    if msg.width and msg.height:
        for f in msg.fields:
            if f.name in fields:
                assert fields[f.name].shape[0] == len(xyz)
                assert fields[f.name].dtype == np.dtype(pc._CODES[f.datatype])


@settings(max_examples=300, deadline=None)
@given(
    st.integers(0, 16).flatmap(lambda h: st.tuples(st.just(h), st.integers(0, 4))),
    st.dictionaries(
        st.sampled_from(["intensity", "ring", "time"]),
        st.sampled_from(["f4", "f8", "u2", "i1", "u4", "i4"]),
        max_size=3,
    ),
    st.booleans(),
    st.integers(0, 9),
    st.integers(0, 2**32 - 1),
)
def test_encode_points_round_trips(shape, extra_types, big, row_padding, seed):
    height, width = shape
    height = max(height, 1)
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(height * width, 3)).astype(np.float32)
    pts[rng.random(len(pts)) < 0.1, 0] = np.nan
    extra = {
        k: _values(rng, pc._DATATYPE_OF[np.dtype(t)], len(pts)) for k, t in extra_types.items()
    }
    lay = encode_points(pts, extra, big_endian=big, height=height, row_padding=row_padding)
    assert len(lay.data) == lay.height * lay.row_step
    np.testing.assert_array_equal(read_points(lay, skip_nans=False), pts)
    np.testing.assert_array_equal(read_xyz(lay), pts[np.isfinite(pts).all(axis=1)])
    got = read_fields(lay, list(extra))
    for k, v in extra.items():
        np.testing.assert_array_equal(got[k], v)
        assert got[k].dtype == v.dtype
    np.testing.assert_array_equal(read_xyz(lay), oracle(lay, ("x", "y", "z"), True))


_HUGE = [2**31, 2**40, 10**9, 50_000_001, 2**63]


_LIES = (
    "truncate",
    "point_step",
    "row_step",
    "width",
    "height",
    "drop",
    "datatype",
    "count",
    "offset",
    "duplicate",
    "huge",
    "data_type",
    "endianness",
)


def corrupt(msg: SimpleNamespace, lies: list[str], seed: int) -> SimpleNamespace:
    """`msg` with the given lies told about it (their values drawn from `seed`)."""
    rng = np.random.default_rng(seed)
    m = SimpleNamespace(**vars(msg))
    m.fields = list(m.fields)
    raw = bytes(m.data)

    def pick(options: list[Any]) -> Any:
        return options[int(rng.integers(len(options)))]

    for kind in lies:
        if kind == "truncate":
            raw = raw[: int(rng.integers(0, max(len(raw), 1)))]
            m.data = raw
        elif kind in ("point_step", "row_step", "width", "height"):
            old = min(max(getattr(m, kind), 0), 1000)
            small = int(rng.integers(-3, old + 10))
            setattr(m, kind, pick([small, small, small, *_HUGE, -(2**40)]))
        elif kind == "drop" and m.fields:
            m.fields.pop(int(rng.integers(len(m.fields))))
        elif kind in ("datatype", "count", "offset") and m.fields:
            i = int(rng.integers(len(m.fields)))
            value = pick([-(2**40), -1, 0, 9, 255, 3, 2**31, *range(1, 9)])
            m.fields[i] = m.fields[i]._replace(**{kind: value})
        elif kind == "duplicate" and m.fields:
            f = pick(m.fields)
            m.fields.append(
                f._replace(offset=int(rng.integers(0, min(max(m.point_step, 0), 1000) + 5)))
            )
        elif kind == "huge":
            m.height, m.width = pick([(10**4, 10**4), (1, 2**40), (2**33, 2**33), (0, 2**63)])
        elif kind == "data_type":
            as_int16 = np.frombuffer(raw, np.uint8).astype(np.int16)
            m.data = pick([None, "abc", 3.0, as_int16, [300, 1], list(raw), bytearray(raw)])
        elif kind == "endianness":
            m.is_bigendian = not m.is_bigendian
    return m


# a valid non-empty layout with one to three lies told about it
corruptions = st.builds(
    lambda case, lies, seed: corrupt(case[0], lies, seed),
    _layouts(1),
    st.lists(st.sampled_from(_LIES), min_size=1, max_size=3),
    st.integers(0, 2**32 - 1),
)


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(corruptions)
def test_corrupted_messages_raise_or_decode_correctly(msg):
    try:
        got = read_xyz(msg)
    except PointCloud2Error as e:
        event(f"raised {e.reason}")
        assert e.reason in {
            "short_data",
            "missing_field",
            "bad_field",
            "bad_size",
            "bad_step",
            "bad_data",
            "bad_message",
        }
        return
    # no error: the message was consistent, and the result is what a byte-by-byte read gives
    # (struct.unpack_from raises here if any read would leave the declared data)
    event("decoded" if len(got) else "decoded, empty")
    want = oracle(msg, ("x", "y", "z"), True)
    np.testing.assert_array_equal(got, want)
    assert safe_read_xyz(msg) is not None
