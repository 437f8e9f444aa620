"""JSON-safe copies of the dicts that go into metadata files (index.json, meta.json, print params):
tuples and numpy values become plain lists and numbers, so a value read back compares equal to the one
written. NaN and infinity are not JSON (other readers refuse the file): they become null."""

from __future__ import annotations

import numpy as np


def jsonable(value, max_array: int | None = None):
    """Arrays larger than max_array elements are summarised as 'array(shape)' instead of written out."""
    if isinstance(value, dict):
        return {str(k): jsonable(v, max_array) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v, max_array) for v in value]
    if isinstance(value, np.ndarray):
        if max_array is not None and value.size > max_array:
            return f"array{value.shape}"
        return jsonable(value.tolist(), max_array)
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, (int, float, str, bool)) or value is None:
        return value
    return repr(value)
