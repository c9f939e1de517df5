"""Array types of the engine's modules (``numpy.typing.NDArray`` aliases)."""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

#: Float arrays (potentials, messages, beliefs, means).
FloatArray: TypeAlias = NDArray[np.float64]
#: Index arrays (variable ids, message columns, rows of a group).
IntArray: TypeAlias = NDArray[np.int64]
#: Masks (which factors update, send, are active).
BoolArray: TypeAlias = NDArray[np.bool_]
#: Any array (inputs whose dtype the caller chooses: masks or indices given as lists).
AnyArray: TypeAlias = NDArray[Any]
#: Rows of a group: an index array, or a slice for all of them (no gather).
Rows: TypeAlias = "IntArray | slice"
#: Per class index, an ``(N_c,)`` mask of the variable → factor messages refreshed.
RefreshMap: TypeAlias = "dict[int, BoolArray] | None"
#: Packed incoming messages of one slot: precision rows ``(T, n)``, information ``(d, n)``.
Incoming: TypeAlias = tuple[FloatArray, FloatArray]
