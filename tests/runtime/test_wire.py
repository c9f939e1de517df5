"""The wire format: round trips, and every malformed or foreign datagram is refused with
its reason (never another exception)."""

import struct
import zlib

import numpy as np
import pytest

from gbp_gtsam.runtime import wire

K = 15


def block(seed=0):
    return np.random.default_rng(seed).normal(size=(K - 1, 24))


def msg(**kw):
    args = dict(kind=wire.MSG, run=0xABCD, src=3, dst=7, step=11, pass_=2,
                fields={"block": block()})
    args.update(kw)
    return wire.encode(**args)


def test_round_trip_is_exact():
    b = block(1)
    d = wire.decode(msg(fields={"block": b}), 0xABCD, 7, K)
    assert (d.kind, d.src, d.dst, d.step, d.pass_) == (wire.MSG, 3, 7, 11, 2)
    assert d.fields["block"].tobytes() == b.tobytes()  # float64 bits, not text


def test_step_round_trip():
    f = {"state": np.arange(4.0), "horizon": np.ones(4), "nb_rid": np.array([2, 5]),
         "nb_up": np.array([True, False]), "nb_dsafe": np.array([2.2, 2.2]),
         "nb_seen_idx": np.array([1]), "nb_seen": np.zeros((1, K - 1, 4)),
         "init_iterations": np.array(3), "init_radius": np.array(1.0)}
    d = wire.decode(wire.encode(wire.STEP, 1, wire.COORD, 4, 9, 0, f), 1, 4, K)
    assert d.fields["init_iterations"].shape == ()
    assert d.fields["nb_up"].tolist() == [1, 0]
    assert np.array_equal(d.fields["state"], f["state"])


def _recrc(data: bytes) -> bytes:
    body = data[:-4]
    return body + struct.pack("<I", zlib.crc32(body))


@pytest.mark.parametrize(
    "make,reason",
    [
        (lambda: b"", "short"),
        (lambda: b"XXXX" + msg()[4:], "magic"),
        (lambda: _recrc(msg()[:4] + bytes([wire.VERSION - 1]) + msg()[5:]), "version"),
        (lambda: _recrc(msg()[:5] + bytes([99]) + msg()[6:]), "kind"),
        (lambda: msg()[:-9] + msg()[-4:], "length"),
        (lambda: msg()[:40] + bytes([msg()[40] ^ 1]) + msg()[41:], "crc"),
        (lambda: msg(run=0x1234), "run"),
        (lambda: msg(dst=8), "address"),
        (lambda: msg(fields={"block": np.zeros((K, 24))}), "body"),  # another horizon
        (lambda: msg(fields={"block": np.full((K - 1, 24), np.nan)}), "body"),
        (lambda: msg(fields={"blk": block()}), "body"),
        (lambda: msg(fields={}), "body"),
        (lambda: msg(fields={"block": block().astype(np.int64)}), "body"),
        (lambda: msg(kind=wire.REPLY, fields={"mean": np.zeros((K, 4))}), "body"),
    ],
)
def test_malformed_or_foreign_is_refused_with_its_reason(make, reason):
    with pytest.raises(wire.WireError) as err:
        wire.decode(make(), 0xABCD, 7, K)
    assert err.value.reason == reason


def test_fuzz_never_raises_anything_else():
    rng = np.random.default_rng(0)
    good = msg()
    refused = 0
    for i in range(3000):
        data = bytearray(good)
        op = i % 3
        if op == 0:  # flip bytes
            for j in rng.integers(0, len(data), size=int(rng.integers(1, 4))):
                data[j] ^= int(rng.integers(1, 256))
        elif op == 1:  # truncate
            data = data[: int(rng.integers(0, len(data)))]
        else:  # random bytes behind a valid header, CRC made right
            data = bytearray(_recrc(bytes(data[:wire.HEADER_SIZE])
                                    + rng.bytes(len(good) - wire.HEADER_SIZE)))
        try:
            wire.decode(bytes(data), 0xABCD, 7, K)
        except wire.WireError as exc:
            assert exc.reason in wire.REASONS
            refused += 1
    assert refused == 3000
