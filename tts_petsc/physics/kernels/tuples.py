"""3-vectors and symmetric 3x3 matrices as tuples, the small algebra of the kernels (tuples stay
in registers; an array view per element would cost reference counting in the element loop)."""
from __future__ import annotations

from .jit import jit


@jit
def lincomb(s, a, t, b):
    """s a + t b of 3-tuples."""
    return (s * a[0] + t * b[0], s * a[1] + t * b[1], s * a[2] + t * b[2])


@jit
def scaled(s, a):
    """s a of a 3-tuple."""
    return (s * a[0], s * a[1], s * a[2])


@jit
def dot(a, b):
    """a . b of 3-tuples."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@jit
def add_scaled6(S, w, x):
    """S + w x for 6-tuples (the upper triangles 00 01 02 11 12 22 of symmetric 3x3 matrices)."""
    return (S[0] + w * x[0], S[1] + w * x[1], S[2] + w * x[2], S[3] + w * x[3], S[4] + w * x[4],
            S[5] + w * x[5])


@jit
def cross_rows(o0, o1, o2):
    """The cross-product matrix W of (o0, o1, o2) (omega x = W x), as a tuple of its rows."""
    return ((0.0, -o2, o1), (o2, 0.0, -o0), (-o1, o0, 0.0))
