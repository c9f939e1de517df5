"""Where messages live and how they are summed: regular blocks and scatter sums.

Messages of a class are columns of ``(R, N_c)`` arrays; a group's slot owns the
columns ``off[s] : off[s] + B``. When a slot's targets form regular blocks (e.g. the
variables of equal chains) gathers and sums become strided views (:func:`block_view`).
"""

from __future__ import annotations

from typing import cast

import numpy as np

from gbp_gtsam.solvers.engine.types import FloatArray, IntArray

#: Most factors per block of the message update (a group is split into equal
#: blocks). The binary kernel works on ``(B,)`` rows only (64 KB at 8,192), so the
#: block mainly amortises numpy's per-call overhead; 2,048 was ~1.25x slower.
BLOCK = 8192

#: Regular blocks of targets: ``(start, n1, n2, stride)`` (see :func:`affine_blocks`).
Blocks = tuple[int, int, int, int]


def affine_blocks(tgt: IntArray, V: int) -> Blocks | None:
    """``(start, n1, n2, stride)`` if ``tgt`` ``(n,)`` is ``start + stride i + k`` for
    ``i < n1, k < n2`` (row-major) with ``n1 stride = V`` and ``start + n2 <= stride``
    (so ``(R, V)`` arrays view it as ``[:, :, start : start + n2]`` of ``(R, n1, stride)``);
    else None."""
    n = tgt.size
    if n == 0:
        return None
    breaks = np.flatnonzero(np.diff(tgt) != 1)
    n2 = int(breaks[0]) + 1 if breaks.size else n
    if n % n2:
        return None
    n1 = n // n2
    stride = int(tgt[n2] - tgt[0]) if n1 > 1 else V
    start = int(tgt[0])
    if stride <= 0 or n1 * stride != V or start + n2 > stride:
        return None
    expect = start + stride * np.arange(n1)[:, None] + np.arange(n2)
    return (start, n1, n2, stride) if np.array_equal(tgt.reshape(n1, n2), expect) else None


def block_view(a: FloatArray, blocks: Blocks) -> FloatArray:
    """The ``(R, n1, n2)`` strided view of ``a`` ``(R, V)`` (contiguous rows) on the
    variables of :func:`affine_blocks` ``blocks``."""
    start, n1, n2, stride = blocks
    return a.reshape(a.shape[0], n1, stride)[:, :, start : start + n2]


def scatter_sum(msg: FloatArray, tgt: IntArray, V: int) -> FloatArray:
    """Messages ``(R, n)`` summed per target variable ``(n,)`` into ``(R, V)``: one
    bincount over (row, variable) pairs sums every row at once."""
    R = msg.shape[0]
    flat = tgt + (V * np.arange(R))[:, None]
    out = np.bincount(flat.ravel(), weights=msg.ravel(), minlength=R * V)
    return cast(FloatArray, out).reshape(R, V)  # (float: weighted counts)
