"""Limit the BLAS thread pools of the loaded OpenBLAS builds (numpy's and scipy's) at run time.

MF-ES's linear algebra works on small matrices (N = 50 representers, n ≤ a few hundred points): on a
loaded 2-core machine OpenBLAS threads spin-wait on each other and one ask() becomes 2–3× slower than
with one thread (measured: 2D, 100 observations, median 0.39 s with the default pool vs 0.15 s with one
thread). Setting OPENBLAS_NUM_THREADS=1 before Python starts does the same; this helper is for processes
that have already imported numpy. It is a no-op where no OpenBLAS is found.
"""
from __future__ import annotations

import ctypes

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads", "openblas_set_num_threads64_",
            "openblas_set_num_threads")
_GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads", "openblas_get_num_threads64_",
            "openblas_get_num_threads")


def _loaded_openblas() -> list[str]:
    try:
        with open("/proc/self/maps", encoding="utf-8") as f:
            paths = {line.split()[-1] for line in f if "openblas" in line.lower() and line.strip().endswith(".so")}
    except OSError:
        return []
    return sorted(paths)


def _libs() -> list[ctypes.CDLL]:
    import numpy  # noqa: F401  (make sure numpy's and scipy's OpenBLAS are loaded)
    import scipy.linalg  # noqa: F401

    libs = []
    for path in _loaded_openblas():
        try:
            libs.append(ctypes.CDLL(path))
        except OSError:
            continue
    return libs


def blas_threads() -> list[int]:
    """The current thread count of every loaded OpenBLAS."""
    out = []
    for lib in _libs():
        for name in _GETTERS:
            fn = getattr(lib, name, None)
            if fn is not None:
                fn.restype = ctypes.c_int
                out.append(int(fn()))
                break
    return out


def limit_blas_threads(n: int = 1) -> int:
    """Set the thread count of every loaded OpenBLAS to n; returns how many libraries were changed."""
    changed = 0
    for lib in _libs():
        for name in _SETTERS:
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(int(n)))
                changed += 1
                break
    return changed
