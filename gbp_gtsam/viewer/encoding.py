"""Compact, lossless-after-quantisation arrays for the viewer's JSON: *blobs*.

A blob is a JSON object ``{"dtype", "shape", "scale", "delta", "data"}``:

* ``data``: base64 of the zlib stream (RFC 1950, what the browser's
  ``DecompressionStream("deflate")`` reads) of the little-endian array bytes;
* ``dtype``: ``"int32"`` or ``"uint8"``; ``shape``: the array's shape;
* ``delta``: how many times the stored array was differenced along axis 0 (0, 1 or 2): the
  decoder takes that many cumulative sums along axis 0 (int32, wrapping like the encoder);
* ``scale``: the decoded integers divided by ``scale`` give the values (``100``: centimetres
  for metres), or ``null`` for plain integers.

Second differences of positions sampled every timestep are mostly 0 or ±1 cm, which zlib
packs into about half a byte per value.
"""

from __future__ import annotations

import base64
import zlib
from typing import Any

import numpy as np

Array = np.ndarray
_DTYPES: dict[str, np.dtype[np.integer[Any]]] = {
    "int32": np.dtype("<i4"),
    "uint8": np.dtype("u1"),
}


def encode(
    values: Array, *, scale: float | None = None, delta: int = 0, dtype: str = "int32"
) -> dict[str, Any]:
    """A blob of ``values`` (quantised to ``1/scale`` when ``scale`` is given).

    Raises:
        ValueError: non-finite values, values out of the dtype's range, or a bad ``delta``.
    """
    if dtype not in _DTYPES:
        raise ValueError(f"blob dtype must be one of {sorted(_DTYPES)}, got {dtype!r}")
    if delta not in (0, 1, 2):
        raise ValueError(f"blob delta must be 0, 1 or 2, got {delta!r}")
    a = np.asarray(values)
    if a.dtype == bool:
        a = a.astype(np.uint8)
    if scale is not None:
        a = np.asarray(a, float)
        if a.size and not np.isfinite(a).all():
            raise ValueError("blob values must be finite (absent samples are not stored)")
        a = np.round(a * scale)
    info = np.iinfo(_DTYPES[dtype])
    if a.size and (a.min() < info.min or a.max() > info.max):
        raise ValueError(
            f"blob values {a.min()}..{a.max()} (after scale {scale}) do not fit {dtype}"
        )
    q = a.astype(_DTYPES[dtype])
    with np.errstate(over="ignore"):  # differences wrap modulo 2**32; the sums wrap back
        for _ in range(delta):
            if len(q):
                q = np.diff(q, axis=0, prepend=np.zeros((1, *q.shape[1:]), q.dtype))
    return {
        "dtype": dtype,
        "shape": list(a.shape),
        "scale": scale,
        "delta": delta,
        "data": base64.b64encode(zlib.compress(q.tobytes(), 6)).decode("ascii"),
    }


def decode(blob: dict[str, Any]) -> Array:
    """The array of a blob: float64 when it has a ``scale``, else its integer dtype."""
    try:
        dt = _DTYPES[blob["dtype"]]
        shape = tuple(int(s) for s in blob["shape"])
        raw = zlib.decompress(base64.b64decode(blob["data"]))
    except (KeyError, TypeError, ValueError, zlib.error) as exc:
        raise ValueError(f"not a viewer blob ({exc!r}): expected keys dtype, shape, data") from exc
    a = np.frombuffer(raw, dtype=dt)
    if a.size != int(np.prod(shape)):
        raise ValueError(f"blob holds {a.size} values, its shape {list(shape)} says otherwise")
    a = a.reshape(shape).copy()
    for _ in range(int(blob.get("delta", 0))):
        a = np.cumsum(a, axis=0, dtype=dt)
    scale = blob.get("scale")
    out: Array = a / float(scale) if scale else a
    return out
