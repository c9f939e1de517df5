import base64
import zlib

import numpy as np
import pytest

from gbp_gtsam.viewer.encoding import decode, encode


@pytest.mark.parametrize("delta", [0, 1, 2])
def test_integers_round_trip_exactly(delta):
    rng = np.random.default_rng(0)
    a = rng.integers(-(2**31), 2**31 - 1, size=(500, 3), dtype=np.int64)  # full int32 range
    b = encode(a, delta=delta)
    assert b["shape"] == [500, 3] and b["delta"] == delta
    np.testing.assert_array_equal(decode(b), a)


@pytest.mark.parametrize("delta", [0, 1, 2])
def test_quantised_floats_within_half_a_quantum(delta):
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.normal(0, 0.3, size=(1000, 2)), axis=0) + 400.0
    out = decode(encode(x, scale=100, delta=delta))
    assert out.dtype == float
    assert np.abs(out - x).max() <= 0.005 + 1e-12


def test_blob_is_zlib_of_little_endian_bytes():
    # the format the browser reads: base64(zlib(int32 LE)), second differences along axis 0
    b = encode(np.array([[1.0], [3.0], [6.0], [10.0]]), scale=1, delta=2)
    raw = np.frombuffer(zlib.decompress(base64.b64decode(b["data"])), "<i4")
    np.testing.assert_array_equal(raw, [1, 1, 1, 1])  # 1, 3-1-... second differences


def test_uint8_and_bool():
    m = np.array([True, False, True, True])
    b = encode(m, dtype="uint8")
    np.testing.assert_array_equal(decode(b).astype(bool), m)


def test_empty_arrays():
    for delta in (0, 2):
        out = decode(encode(np.zeros((0, 2)), scale=100, delta=delta))
        assert out.shape == (0, 2)


def test_bad_input_names_the_problem():
    with pytest.raises(ValueError, match="finite"):
        encode(np.array([1.0, np.nan]), scale=100)
    with pytest.raises(ValueError, match="do not fit int32"):
        encode(np.array([3e7]), scale=100)
    with pytest.raises(ValueError, match="delta"):
        encode(np.zeros(3), delta=3)
    with pytest.raises(ValueError, match="dtype"):
        encode(np.zeros(3), dtype="float16")
    with pytest.raises(ValueError, match="not a viewer blob"):
        decode({"dtype": "int32", "shape": [2], "data": "not base64 zlib"})
    b = encode(np.arange(4))
    b["shape"] = [5]
    with pytest.raises(ValueError, match="shape"):
        decode(b)
