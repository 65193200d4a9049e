"""Optional compilation of the per-sample kernels (``pip install rtcontrol[fast]``).

`jit` is ``numba.njit(cache=True)`` when numba is installed, else the
identity: the kernels are plain Python/NumPy either way, written with
explicit scalar loops (no BLAS calls, no pairwise sums) so that the compiled
and the interpreted kernel do the same floating-point operations in the same
order. The python-control blocks and the fast driver (`rtcontrol.fast`) call
the same decorated functions, so within one process both paths run the same
code. Compiled code is cached on disk (``__pycache__``): the compile time
(~10-20 s for the linear loop) is paid once per installation, not per run.

Set ``RTCONTROL_JIT=0`` in the environment before importing rtcontrol to
use the interpreted kernels even when numba is installed (the fallback, as
in CI, where numba is not installed).
"""

from __future__ import annotations

import os

__all__ = ["HAVE_NUMBA", "jit"]

try:  # pragma: no cover - depends on the environment
    if os.environ.get("RTCONTROL_JIT", "1") == "0":
        raise ImportError("disabled by RTCONTROL_JIT=0")
    import numba as _numba
except ImportError:
    _numba = None

HAVE_NUMBA = _numba is not None


def jit(fn):
    """Compile `fn` with numba (nopython, cached) if available, else return it."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True)(fn)
