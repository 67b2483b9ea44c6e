"""PointCloud2 `data` as any object of the buffer protocol (contiguous or not: a strided
memoryview, a Fortran-ordered one, array.array, bytearray, mmap-like views) decodes exactly
as its bytes would; what is no buffer is refused as bad_data, never a BufferError."""

from __future__ import annotations

import array
from collections import Counter

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from arte.io.pointcloud2 import encode_points, read_xyz, safe_read_xyz
from tests.io.test_pointcloud2 import msg_of


def _cloud(seed: int, n: int) -> np.ndarray:
    pts = np.random.default_rng(seed).normal(size=(n, 3)).astype(np.float32)
    return pts


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    n=st.integers(1, 40),
    stride=st.integers(1, 4),
    kind=st.sampled_from(["strided", "fortran", "array", "bytearray", "memoryview", "2d"]),
)
def test_any_buffer_decodes_as_its_bytes(seed: int, n: int, stride: int, kind: str) -> None:
    pts = _cloud(seed, n)
    lay = encode_points(pts, {"intensity": np.zeros(n, np.float32)})
    raw = lay.data
    if kind == "strided":  # the message's bytes every `stride`-th byte of a larger buffer
        big = np.zeros(len(raw) * stride, np.uint8)
        big[::stride] = np.frombuffer(raw, np.uint8)
        data: object = memoryview(big)[::stride]
        assert stride == 1 or not data.contiguous  # type: ignore[attr-defined]
    elif kind == "fortran":  # a (rows, cols) view whose logical order is the bytes
        rows = 16 if len(raw) % 16 == 0 else 1
        arr = np.asfortranarray(np.frombuffer(raw, np.uint8).reshape(rows, -1))
        data = memoryview(arr)
    elif kind == "array":
        data = array.array("B", raw)
    elif kind == "bytearray":
        data = bytearray(raw)
    elif kind == "memoryview":
        data = memoryview(raw)
    else:  # a 2-d C-ordered memoryview of a non-byte format
        data = memoryview(bytearray(raw)).cast("B", (len(raw) // 4, 4))
    got = read_xyz(msg_of(lay, data=data))
    np.testing.assert_array_equal(got, pts)


def test_what_is_no_buffer_is_counted_as_bad_data() -> None:
    lay = encode_points(_cloud(0, 4))
    released = memoryview(lay.data)
    released.release()
    counter: Counter[str] = Counter()
    for data in (released, object(), 3.5, "text"):
        assert safe_read_xyz(msg_of(lay, data=data), counter) is None
    assert counter == {"pointcloud2_bad_data": 4}
