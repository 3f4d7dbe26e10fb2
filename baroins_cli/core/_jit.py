"""numba's ``njit``, or a stand-in that leaves the function as it is when numba is missing.

numba is a hard dependency; the stand-in only keeps the modules importable for tooling
(docs, the kernel generator, an environment being repaired).  Every module that compiles
kernels imports ``njit`` from here, so there is one fallback, not one per module.
"""
from __future__ import annotations

try:
    from numba import njit
except ImportError:  # pragma: no cover
    def njit(*a, **k):
        """``@njit`` and ``@njit(...)`` both return the function unchanged."""
        return (lambda f: f) if not (a and callable(a[0])) else a[0]

#: LLVM fast-math *without* nnan/ninf: NaN (no-gain markers) and inf (gate off) stay exact;
#: reassociation and fused multiply-add let the small matrix loops vectorise.
FASTMATH = {"reassoc", "contract", "arcp", "nsz", "afn"}

__all__ = ["njit", "FASTMATH"]
