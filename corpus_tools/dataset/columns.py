"""Arrow columns to numpy without importing pandas.

``pyarrow.Array.to_numpy`` imports pandas on its first call (seconds on a busy machine,
more than the whole read of an utterance). The corpus tables hold primitive columns
(integers, floats, booleans) without nulls, so :func:`column_numpy` views the data
buffer directly (booleans are unpacked from their bitmap); a column with nulls, or of
another type, falls back to ``to_numpy``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

_NUMERIC = {
    "int8": np.int8,
    "int16": np.int16,
    "int32": np.int32,
    "int64": np.int64,
    "uint8": np.uint8,
    "uint16": np.uint16,
    "uint32": np.uint32,
    "uint64": np.uint64,
    "float": np.float32,
    "double": np.float64,
}


def array_numpy(arr: Any) -> np.ndarray:
    """One Arrow array (not chunked) as a numpy array (a copy, writable)."""
    kind = str(arr.type)
    if arr.null_count == 0 and (kind in _NUMERIC or kind == "bool"):
        buf = arr.buffers()[1]
        if kind == "bool":
            bits = np.frombuffer(buf, np.uint8)
            out = np.unpackbits(bits, bitorder="little")[arr.offset : arr.offset + len(arr)]
            return out.astype(bool)
        dtype = np.dtype(_NUMERIC[kind])
        return np.frombuffer(buf, dtype, len(arr), arr.offset * dtype.itemsize).copy()
    return arr.to_numpy(zero_copy_only=False)


def column_numpy(table: Any, name: str) -> np.ndarray:
    """A table column (all its chunks) as one numpy array."""
    chunks = table.column(name).chunks
    if len(chunks) == 1:
        return array_numpy(chunks[0])
    if not chunks:
        return np.zeros(0)
    return np.concatenate([array_numpy(c) for c in chunks])
