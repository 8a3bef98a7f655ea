"""Fused multiply-add, ``a * b + c`` with one rounding, for the kernels.

numba has no ``math.fma``; this calls LLVM's intrinsic, which is one
instruction on CPUs with FMA (x86-64 since Haswell, every ARMv8) and a
correctly rounded library call elsewhere. Loops over it still vectorise.
"""

from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (float64)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fn = builder.module.declare_intrinsic(
            "llvm.fma", [double], ir.FunctionType(double, [double, double, double])
        )
        return builder.call(fn, args)

    return sig, codegen
