"""A fused multiply-add for numba kernels: :func:`fma` (``x * y + z`` rounded once).

The kernels are compiled without any fast-math flag, so LLVM evaluates every expression exactly as
written (IEEE 754, no contraction, no reassociation); where a multiply-add should be fused, the
kernel says so with :func:`fma`. The rounding of each expression is then fixed by its source text,
not by the compiler's choices (which of ``a*b + c*d`` to fuse depends on how the SLP vectoriser
orders the operands), so two kernels that evaluate the same expressions give the same bits — the
single-passage kernel and the lanes of the batched one, a freshly compiled kernel and a cached one.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, x, y, z):  # pragma: no cover - numba
    """``x * y + z`` with one rounding (LLVM's ``llvm.fma.f64``; float64 arguments only)."""
    if not all(isinstance(t, types.Float) and t.bitwidth == 64 for t in (x, y, z)):
        return None
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen
