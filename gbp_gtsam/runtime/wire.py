"""The runtime's wire format: versioned, validated, addressed.

Every datagram is ``header | body | crc32``::

    header  "<4sBBIIIIHI": magic b"GBPZ", version (2), kind, run token (u32),
            src (u32), dst (u32), step (u32), pass (u16), body length (u32)
    body    a sequence of named arrays: u8 name length, name (ascii), u8 dtype code
            (0 float64, 1 int64, 2 uint8), u8 ndim, ndim x u32 dims, little-endian data
    crc32   u32 of header + body

``src``/``dst`` are robot ids for robot traffic; the coordinator is :data:`COORD`, a
worker process ``WORKER + wid``. :func:`decode` raises :class:`WireError` (with a reason
from :data:`REASONS`) for anything that is not a well-formed datagram of this version
and run addressed to the caller, with the fields its kind requires, of the shapes
expected and finite; a receiver counts the reason and drops the datagram.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import Any, TypeAlias

import numpy as np

Array = np.ndarray
#: a field's dimension in a schema: a size, ``"K"`` or ``"m"`` (the receiver's K and
#: K - 1), or None (free)
Dim: TypeAlias = int | str | None
#: a field's schema: its dtype code and shape
FieldSchema: TypeAlias = tuple[int, tuple[Dim, ...]]

MAGIC = b"GBPZ"
#: 2: kind FAIL (an exact-mode robot's pass past the hard limit)
VERSION = 2
_HEADER = struct.Struct("<4sBBIIIIHI")
_CRC = struct.Struct("<I")
HEADER_SIZE = _HEADER.size
#: the coordinator's address; worker ``w``'s is ``WORKER + w``
COORD = 0xFFFFFFFF
WORKER = 0xFF000000

# kinds
MSG = 1  # robot -> robot: a (K-1, 24) message block for one external pass
STEP = 2  # coordinator -> robot: the timestep's command
REPLY = 3  # robot -> coordinator: means, segments, iterations
DROP = 4  # coordinator -> robot: forget the robot (despawned)
MESH = 5  # coordinator -> worker: ping every other worker (epoch in `step`)
PING = 6  # worker -> worker
MESH_OK = 7  # worker -> coordinator: heard every other worker
STATS = 8  # coordinator -> worker: send your counters
STATS_REPLY = 9  # worker -> coordinator
STOP = 10  # coordinator -> worker: exit
HELLO = 11  # worker -> coordinator: the process is up
FAIL = 12  # robot -> coordinator: exact mode, a pass's blocks missing past the hard limit

KINDS = {
    MSG: "msg", STEP: "step", REPLY: "reply", DROP: "drop", MESH: "mesh", PING: "ping",
    MESH_OK: "mesh_ok", STATS: "stats", STATS_REPLY: "stats_reply", STOP: "stop",
    HELLO: "hello", FAIL: "fail",
}
REASONS = ("short", "magic", "version", "kind", "length", "crc", "run", "address", "body")

_DTYPES: dict[int, np.dtype[Any]] = {0: np.dtype("<f8"), 1: np.dtype("<i8"), 2: np.dtype("u1")}
_CODES = {v: k for k, v in _DTYPES.items()}

#: per kind: field -> (dtype code, shape with None for a free dimension); K-dependent
#: dimensions are checked against the receiver's K (see :func:`decode`)
_SCHEMA: dict[int, dict[str, FieldSchema]] = {
    MSG: {"block": (0, ("m", 24))},
    STEP: {
        "state": (0, (4,)),
        "horizon": (0, (4,)),
        "nb_rid": (1, (None,)),
        "nb_up": (2, (None,)),
        "nb_dsafe": (0, (None,)),
    },
    REPLY: {"mean": (0, ("K", 4)), "segments": (1, ("K",)), "iterations": (1, ())},
    STATS_REPLY: {"names": (2, (None,)), "robots": (1, (None,)), "counts": (1, (None, None))},
    FAIL: {"missing": (1, (None,)), "waited": (0, ())},  # senders absent, s waited
}
#: optional fields per kind
_OPTIONAL: dict[int, dict[str, FieldSchema]] = {
    STEP: {
        "nb_seen_idx": (1, (None,)),  # which neighbours carry a view (down links)
        "nb_seen": (0, (None, "m", 4)),
        "init_mean": (0, ("K", 4)),
        "init_segments": (1, ("K",)),
        "init_iterations": (1, ()),
        "init_radius": (0, ()),
        "init_path": (0, (None, 2)),
    },
}


class WireError(ValueError):
    """A datagram that is dropped; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass
class Datagram:
    kind: int
    run: int
    src: int
    dst: int
    step: int
    pass_: int
    fields: dict[str, Array] = field(default_factory=dict)


def encode(
    kind: int,
    run: int,
    src: int,
    dst: int,
    step: int = 0,
    pass_: int = 0,
    fields: dict[str, Array] | None = None,
) -> bytes:
    """One datagram (see the module docstring)."""
    parts = []
    for name, value in (fields or {}).items():
        arr = np.asarray(value)
        dt = np.dtype("<f8") if arr.dtype.kind == "f" else (
            np.dtype("u1") if arr.dtype.kind == "b" or arr.dtype == np.uint8 else np.dtype("<i8")
        )
        arr = np.array(arr, dtype=dt, order="C")  # (ascontiguousarray makes 0-d 1-d)
        nb = name.encode("ascii")
        parts.append(struct.pack("<B", len(nb)) + nb)
        parts.append(struct.pack(f"<BB{arr.ndim}I", _CODES[dt], arr.ndim, *arr.shape))
        parts.append(arr.tobytes())
    body = b"".join(parts)
    head = _HEADER.pack(MAGIC, VERSION, kind, run, src, dst, step, pass_, len(body))
    return head + body + _CRC.pack(zlib.crc32(head + body))


def peek(data: bytes) -> tuple[int, int, int]:
    """``(kind, src, dst)`` of a datagram without validating its body (WireError if its
    header is not readable)."""
    if len(data) < HEADER_SIZE + _CRC.size:
        raise WireError("short", f"{len(data)} bytes")
    magic, _, kind, _, src, dst, *_ = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError("magic", repr(magic))
    return kind, src, dst


def decode(data: bytes, run: int, dst: int | None, K: int | None = None) -> Datagram:
    """Validate and decode ``data`` for the receiver ``dst`` of run ``run`` whose horizon
    has ``K`` variables (None: not checked). Raises :class:`WireError`."""
    try:
        data = bytes(data)
    except TypeError as exc:
        raise WireError("short", str(exc)) from None
    if len(data) < HEADER_SIZE + _CRC.size:
        raise WireError("short", f"{len(data)} bytes")
    magic, version, kind, token, src, to, step, pass_, n = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError("magic", repr(magic))
    if version != VERSION:
        raise WireError("version", f"version {version}, expected {VERSION}")
    if kind not in KINDS:
        raise WireError("kind", f"kind {kind}")
    if len(data) != HEADER_SIZE + n + _CRC.size:
        raise WireError("length", f"{len(data)} bytes for a body of {n}")
    (crc,) = _CRC.unpack_from(data, HEADER_SIZE + n)
    if crc != zlib.crc32(data[: HEADER_SIZE + n]):
        raise WireError("crc")
    if token != run:
        raise WireError("run", f"run {token:#x}, expected {run:#x}")
    if dst is not None and to != dst:
        raise WireError("address", f"addressed to {to}, received by {dst}")
    fields = _body(data, HEADER_SIZE, HEADER_SIZE + n)
    _check(kind, fields, K)
    return Datagram(kind, token, src, to, step, pass_, fields)


def _body(data: bytes, i: int, end: int) -> dict[str, Array]:
    out: dict[str, Array] = {}
    try:
        while i < end:
            (ln,) = struct.unpack_from("<B", data, i)
            name = data[i + 1 : i + 1 + ln].decode("ascii")
            i += 1 + ln
            code, ndim = struct.unpack_from("<BB", data, i)
            i += 2
            if code not in _DTYPES or ndim > 4:
                raise WireError("body", f"field {name!r}: dtype {code}, ndim {ndim}")
            shape = struct.unpack_from(f"<{ndim}I", data, i)
            i += 4 * ndim
            dt = _DTYPES[code]
            size = int(np.prod(shape, dtype=np.int64)) * dt.itemsize
            if i + size > end or name in out:
                raise WireError("body", f"field {name!r} overruns the body or repeats")
            out[name] = np.frombuffer(data, dtype=dt, count=size // dt.itemsize, offset=i).reshape(
                shape
            )
            i += size
    except (struct.error, UnicodeDecodeError, ValueError) as exc:
        if isinstance(exc, WireError):
            raise
        raise WireError("body", str(exc)) from None
    return out


def _check(kind: int, fields: dict[str, Array], K: int | None) -> None:
    need = _SCHEMA.get(kind, {})
    opt = _OPTIONAL.get(kind, {})
    for name in fields:
        if name not in need and name not in opt:
            raise WireError("body", f"unknown field {name!r} for kind {KINDS[kind]}")
    for name in need:
        if name not in fields:
            raise WireError("body", f"kind {KINDS[kind]} lacks field {name!r}")
    sizes = {} if K is None else {"K": K, "m": K - 1}
    for name, arr in fields.items():
        code, shape = need.get(name) or opt[name]
        if arr.dtype != _DTYPES[code] or arr.ndim != len(shape):
            raise WireError("body", f"field {name!r}: {arr.dtype}{arr.shape}, expected {shape}")
        for got, want in zip(arr.shape, shape, strict=True):
            want = sizes.get(want, want) if isinstance(want, str) else want
            if isinstance(want, int) and got != want:
                raise WireError("body", f"field {name!r} shape {arr.shape}, expected {shape}")
        if code == 0 and not np.all(np.isfinite(arr)):
            raise WireError("body", f"field {name!r} is not finite")
    if kind == STEP:
        n = fields["nb_rid"].shape[0]
        if fields["nb_up"].shape[0] != n or fields["nb_dsafe"].shape[0] != n:
            raise WireError("body", "neighbour fields of different lengths")
        if np.any(fields["nb_dsafe"] <= 0):
            raise WireError("body", "non-positive d_safe")
        idx = fields.get("nb_seen_idx")
        seen = fields.get("nb_seen")
        if (idx is None) != (seen is None) or (
            idx is not None
            and seen is not None
            and (idx.size != seen.shape[0] or np.any((idx < 0) | (idx >= n)))
        ):
            raise WireError("body", "neighbour views do not match the neighbours")
