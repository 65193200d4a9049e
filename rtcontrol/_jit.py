"""Optional compilation of the per-sample kernels (``pip install rtcontrol[fast]``).

`jit` is ``numba.njit(cache=True)`` when numba is installed, else the
identity: the kernels are plain Python/NumPy either way, written with
explicit scalar loops (no BLAS calls, no pairwise sums) so that the compiled
and the interpreted kernel do the same floating-point operations in the same
order. The python-control blocks and the fast driver (`rtcontrol.loops.compiled`) call
the same decorated functions, so within one process both paths run the same
code. Compiled code is cached on disk (``__pycache__``): the compile time
is paid once per installation, not per run (benchmarks/README.md).

numba's cache does not notice a change in a kernel called from *another*
module (the fast driver inlines the estimator's kernels), so a stale
compiled driver could survive an edit or upgrade of a kernel. `_fresh_cache`
guards against that: it hashes the sources of the modules that use `jit`
and deletes every cached ``*.nbi``/``*.nbc`` file under the package when
the hash changed (editing any other module costs no recompilation).

Set ``RTCONTROL_JIT=0`` in the environment before importing rtcontrol to
use the interpreted kernels even when numba is installed (the fallback, as
in CI, where numba is not installed).
"""

from __future__ import annotations

import hashlib
import os
import pathlib

__all__ = ["HAVE_NUMBA", "interpreted", "jit", "jit_inline", "plan_update"]

try:  # pragma: no cover - depends on the environment
    if os.environ.get("RTCONTROL_JIT", "1") == "0":
        raise ImportError("disabled by RTCONTROL_JIT=0")
    import numba as _numba
except ImportError:
    _numba = None

HAVE_NUMBA = _numba is not None


def _fresh_cache() -> None:
    """Drop numba's cache files if a module with compiled kernels changed."""
    root = pathlib.Path(__file__).parent
    try:
        h = hashlib.sha1()
        for f in sorted(root.rglob("*.py")):
            text = f.read_bytes()
            if b"_jit import" in text or f.name == "_jit.py":
                h.update(str(f.relative_to(root)).encode() + b"\0" + text)
        stamp = root / "__pycache__" / "rtcontrol-jit.stamp"
        if stamp.exists() and stamp.read_text() == h.hexdigest():
            return
        for pattern in ("*.nbi", "*.nbc"):
            for f in root.rglob(pattern):
                f.unlink()
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(h.hexdigest())
    except OSError:  # read-only installation: numba caches elsewhere or not
        pass


if HAVE_NUMBA:
    _fresh_cache()


def jit(fn):
    """Compile `fn` with numba (nopython, cached) if available, else return it."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True)(fn)


def jit_sums(fn):
    """`jit` with the sums of the kernel reassociated (numba's ``fastmath``
    flags 'reassoc' and 'contract' only: NaN and inf keep their meaning), so
    that its dot products vectorise. The result is fixed by the compiled
    code, the same for every caller; the interpreted form sums in order (the
    two agree to rounding)."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})(fn)


def jit_inline(fn):
    """`jit`, and inlined into compiled callers (numba's ``inline='always'``):
    for a per-sample kernel called from a loop, where the call itself (its
    many arguments) would cost as much as the work."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True, inline="always")(fn)


def interpreted(kernel):
    """The plain-Python form of a `jit` kernel, for Python-callable arguments."""
    return getattr(kernel, "py_func", kernel)


def plan_update(x, y: float, u: float, plan):
    """``type(plan).kernel(x, y, u, plan)``: the update kernel a block's plan
    names (a NamedTuple whose class attribute ``kernel`` is its update
    function, e.g. `rtcontrol.estimators.output_error.OEPlan`).

    A compiled caller chooses the kernel when it is compiled, from the plan's
    type (numba's ``overload``): one driver serves every estimator whose plan
    names a kernel, and compiles only the kernel it runs.
    """
    return type(plan).kernel(x, y, u, plan)


if _numba is not None:
    from numba.extending import overload as _overload

    @_overload(plan_update)
    def _plan_update_typed(x, y, u, plan):
        kernel = plan.instance_class.kernel

        def impl(x, y, u, plan):
            return kernel(x, y, u, plan)

        return impl
