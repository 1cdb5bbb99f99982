"""A software prefetch hint for numba kernels (LLVM's ``llvm.prefetch``; x86 ``prefetcht0``).

``prefetch(a, i)`` asks the CPU to bring the cache line holding ``a[i]`` (``a[i, 0]`` for a
2-D array) into the cache, without waiting for it and without any effect on the results: a
hint only, and an address out of bounds is never dereferenced (no bounds check is needed).

Why: at N ≳ 2·10⁴ the event loop's hot arrays outgrow the caches, and the records of the
next event's particle are known (as the tree's runner-up) one whole event before they are
read; requested early, their latency overlaps the current event (``loop.run_events``).
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def prefetch(typingctx, arr, idx):
    """Prefetch the line of ``arr[idx]`` (first element of row ``idx`` for 2-D ``arr``)."""
    if not isinstance(arr, types.Array) or not isinstance(idx, types.Integer):
        return None
    sig = types.void(arr, idx)

    def codegen(context, builder, signature, args):
        aryty, idxty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        index = context.cast(builder, args[1], idxty, types.intp)
        zero = context.get_constant(types.intp, 0)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary,
                                       [index] + [zero] * (aryty.ndim - 1), wraparound=False)
        i8p = builder.bitcast(ptr, ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p.type, i32, i32, i32])
        # named by llvmlite for its pointer kind (llvm.prefetch.p0, or .p0i8 with typed
        # pointers on older LLVM)
        fn = builder.module.declare_intrinsic("llvm.prefetch", [i8p.type], fnty)
        # (address, read = 0, locality 3 = keep in all levels, data cache = 1)
        builder.call(fn, [i8p, i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return sig, codegen
