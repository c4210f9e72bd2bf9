"""A fused multiply-add and a branch-free select for the numba kernels: :func:`fma`, :func:`select`.

The kernels are compiled without any fast-math flag, so LLVM evaluates every expression exactly as
written (IEEE 754, no contraction, no reassociation); where a multiply-add should be fused, the
kernel says so with :func:`fma`. The rounding of each expression is then fixed by its source text,
not by the compiler's choices (which of ``a*b + c*d`` to fuse depends on how the SLP vectoriser
orders the operands), so two kernels that evaluate the same expressions give the same bits: the
single-passage kernel and the lanes of the batched one, a freshly compiled kernel and a cached one.

Both functions also run as plain Python (:func:`fma` by Dekker's exact product and a correctly
rounded sum), so the kernels'
``py_func`` can be checked line by line; inside compiled code they are one LLVM instruction each.
"""

from __future__ import annotations

import math

from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload


def fma(x: float, y: float, z: float) -> float:
    """``x * y + z`` rounded once (to nearest, ties to even), for float64 arguments.

    Examples
    --------
    >>> e = 2.0 ** -30
    >>> (1 + e) * (1 - e) - 1.0, fma(1 + e, 1 - e, -1.0) == -(e * e)
    (0.0, True)
    """
    x, y, z = float(x), float(y), float(z)
    p = x * y
    if not (math.isfinite(p) and math.isfinite(z)) or abs(x) > 1e150 or abs(y) > 1e150:
        return p + z  # non-finite (or near-overflow) operands: no rounding to speak of
    # Dekker's exact product p + e = x·y (Veltkamp splitting), then one correctly rounded sum
    xh, xl = _split(x)
    yh, yl = _split(y)
    e = ((xh * yh - p) + xh * yl + xl * yh) + xl * yl
    return math.fsum((p, e, z))


def _split(a: float) -> tuple[float, float]:
    c = 134217729.0 * a  # 2**27 + 1
    h = c - (c - a)
    return h, a - h


def select(cond: bool, x: float, y: float) -> float:
    """``x if cond else y``; in compiled code one LLVM ``select`` (no branch, so it vectorises)."""
    return x if cond else y


def _f64(*ts) -> bool:
    return all(isinstance(t, types.Float) and t.bitwidth == 64 for t in ts)


@intrinsic
def _fma_llvm(typingctx, x, y, z):  # pragma: no cover - numba
    if not _f64(x, y, z):
        return None
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@intrinsic
def _select_llvm(typingctx, cond, x, y):  # pragma: no cover - numba
    if not isinstance(cond, types.Boolean) or not _f64(x, y):
        return None
    sig = types.float64(types.boolean, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        c, a, b = args
        return builder.select(c, a, b)

    return sig, codegen


@overload(fma, inline="always")
def _fma_overload(x, y, z):  # pragma: no cover - numba
    if _f64(x, y, z):
        return lambda x, y, z: _fma_llvm(x, y, z)
    return None


@overload(select, inline="always")
def _select_overload(cond, x, y):  # pragma: no cover - numba
    if isinstance(cond, types.Boolean) and _f64(x, y):
        return lambda cond, x, y: _select_llvm(cond, x, y)
    return None
