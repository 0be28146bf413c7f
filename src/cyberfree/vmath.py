"""Elementary functions a lane loop can vectorise (numba): sine, cosine, square root.

numba lowers ``math.sin``, ``math.cos`` and ``math.sqrt`` to libm calls, and a call keeps a
loop scalar. These are written in arithmetic, selects and LLVM intrinsics only, so a model's
step that uses them runs four lanes per AVX2 instruction (docs/models.md §2).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["cos", "sin", "sincos", "sqrt"]

_TWO_OVER_PI = 0.6366197723675814
# π/2 split in two (Cody-Waite): q·_PIO2_HI is exact for |q| < 2^20
_PIO2_HI = 1.5707963267341256
_PIO2_LO = 6.077100506506192e-11


@intrinsic
def _llvm_sqrt(typingctx, x):
    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.sqrt", [ir.DoubleType()])
        return builder.call(fn, args)
    return types.float64(types.float64), codegen


@njit(cache=True, error_model="numpy")
def sqrt(x):
    """IEEE square root (correctly rounded: the bits of ``math.sqrt``), as LLVM's intrinsic."""
    return _llvm_sqrt(x)


@njit(cache=True, error_model="numpy")
def sincos(x):
    """``(sin x, cos x)`` within 1e-15 of libm for |x| ≤ 1e5 (relative to 1): x reduced by
    the nearest multiple q of π/2, Taylor polynomials to degree 15 and 16 on |r| ≤ π/4,
    and the quadrant chosen by selects, not branches."""
    q = np.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - q * _PIO2_HI) - q * _PIO2_LO
    r2 = r * r
    s = r * (1.0 + r2 * (-1.0 / 6.0 + r2 * (1.0 / 120.0 + r2 * (-1.0 / 5040.0 + r2 * (
        1.0 / 362880.0 + r2 * (-1.0 / 39916800.0 + r2 * (1.0 / 6227020800.0 + r2 * (
            -1.0 / 1307674368000.0))))))))
    c = 1.0 + r2 * (-0.5 + r2 * (1.0 / 24.0 + r2 * (-1.0 / 720.0 + r2 * (1.0 / 40320.0 + r2 * (
        -1.0 / 3628800.0 + r2 * (1.0 / 479001600.0 + r2 * (-1.0 / 87178291200.0 + r2 * (
            1.0 / 20922789888000.0))))))))
    m = q - 4.0 * np.floor(q * 0.25)  # the quadrant, 0..3, as a float
    odd = (m == 1.0) | (m == 3.0)
    sn = c if odd else s
    cs = s if odd else c
    sn = -sn if m >= 2.0 else sn
    cs = -cs if (m == 1.0) | (m == 2.0) else cs
    return sn, cs


@njit(cache=True, error_model="numpy")
def sin(x):
    """:func:`sincos`'s sine."""
    return sincos(x)[0]


@njit(cache=True, error_model="numpy")
def cos(x):
    """:func:`sincos`'s cosine."""
    return sincos(x)[1]
