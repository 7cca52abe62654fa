"""The products' Arrow-to-numpy conversions, against pyarrow's own ``to_numpy``."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from corpus_tools.products import arrow_to_numpy, numpy_to_arrow


@pytest.mark.parametrize(
    "values",
    [
        pa.array(np.arange(-50, 50, dtype=np.int8)),
        pa.array(np.arange(-5, 995, dtype=np.int16)),
        pa.array(np.arange(1000, dtype=np.int32)),
        pa.array(np.linspace(-3, 3, 1001, dtype=np.float32)),
        pa.array(np.r_[np.linspace(0, 1, 1000), np.nan]),
        pa.array(np.arange(1001) % 3 == 0),
        pa.array([1.5, None, 2.5], pa.float32()),
        pa.array([True, None, False]),
    ],
    ids=[
        "int8",
        "int16",
        "int32",
        "float32",
        "float64-nan",
        "bool",
        "float-null",
        "bool-null",
    ],
)
def test_arrow_numpy_helpers_match_pyarrow(values):
    """The buffer-level conversions (which spare a job pyarrow's pandas import) give
    what ``to_numpy`` gives, also for slices at any offset, empty ones and chunked
    columns; with nulls they fall back to ``to_numpy``."""
    n = len(values)
    parts = [values.slice(a, b - a) for a, b in ((1, n), (3, 3 + n // 4), (7, 7))]
    chunked = pa.chunked_array([values.slice(0, 2), values])
    for arr in (values, *parts, chunked):
        got = arrow_to_numpy(arr)
        ref = arr.to_numpy(zero_copy_only=False)
        if ref.dtype == object:
            ref = ref.astype(bool)
            got = got.astype(bool)
        assert got.dtype == ref.dtype
        np.testing.assert_array_equal(got, ref)
    if values.null_count == 0 and not pa.types.is_boolean(values.type):
        plain = values.to_numpy()
        back = numpy_to_arrow(plain[::-1])
        ref = pa.array(plain[::-1])
        assert back.type == ref.type and back.null_count == ref.null_count == 0
        np.testing.assert_array_equal(back.to_numpy(), ref.to_numpy())
