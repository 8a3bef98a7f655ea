"""The bits of a float64 as an int64, for the kernels.

numba has no scalar bit cast (``view`` is for arrays); this is LLVM's
``bitcast``, no instruction at all, and loops over it still vectorise.
"""

from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@intrinsic
def float_bits(typingctx, x):
    """The IEEE 754 bits of the float64 ``x``, as an int64 (``x.view(np.int64)``)."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen
