"""Small 3-vector operations on the last axis, for the per-output and per-step Python paths.

``np.cross`` costs ~13-22 us a call on the 3-node arrays of a paper scene, most of it in moving
axes about; :func:`cross` computes the same components directly (equal to ``np.cross`` to the
last bit for float64 inputs: the same products and differences), ~2x faster.
"""
from __future__ import annotations

import numpy as np


def cross(a, b) -> np.ndarray:
    """Cross product a x b of (..., 3) arrays (broadcast), as ``np.cross(a, b)``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out
