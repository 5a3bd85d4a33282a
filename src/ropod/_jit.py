"""Optional compilation of the per-step kernels.

Every kernel in ropod is written once, as plain scalar Python that reads like
the thesis equations. With numba installed (``pip install ropod[fast]``) the
kernels are compiled; without it they run unchanged as Python (same numbers,
about 100x slower). ``NUMBA_DISABLE_JIT=1`` forces the Python path.

Compiled kernels are cached on disk. numba's own cache only notices changes
to the file of the cached function, not to the kernels it inlines from other
modules, so a stale kernel could survive an edit or an upgrade. The cache
therefore lives in a directory named after a hash of the whole package's
source (``$ROPOD_CACHE_DIR`` or ``~/.cache/ropod``): any change to any
kernel starts a fresh cache.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def _source_hash() -> str:
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


try:  # pragma: no cover - exercised by whichever environment runs the tests
    import numba as _numba

    JIT = not _numba.config.DISABLE_JIT
    _root = Path(os.environ.get("ROPOD_CACHE_DIR", Path.home() / ".cache" / "ropod"))
    _numba.config.CACHE_DIR = str(_root / f"numba-{_source_hash()}")

    # error_model="numpy": a division by zero gives inf/NaN like numpy instead of
    # a Python exception; every kernel checks its results for finiteness itself,
    # and not having to raise removes a per-call cost numba pays otherwise.
    _OPTIONS = dict(cache=True, nogil=True, error_model="numpy")
    _UNCACHED = dict(_OPTIONS, cache=False)

    def njit(func):
        return _numba.njit(**_OPTIONS)(func)

    def njit_parallel(func):
        return _numba.njit(parallel=True, **_OPTIONS)(func)

    # Per-step kernels never allocate, so they run without numba's reference-
    # counted runtime (NRT): with it, every array handed between compiled
    # functions is incref'd and decref'd atomically, measured 80 ns per
    # controller step with its five arrays, more than the step's arithmetic.
    # "_nrt" is a flag of numba's own target options (0.60-0.68); should a
    # numba drop it, the kernels still compile, only slower.
    def _probe():
        return 0

    try:
        _numba.njit(_nrt=False, cache=True)(_probe)()
        _NO_NRT = {"_nrt": False}
    except KeyError:  # pragma: no cover - a numba without the flag
        _NO_NRT = {}

    def njit_kernel(func):
        """A per-step kernel that allocates nothing (arrays come from its caller)."""
        return _numba.njit(**_NO_NRT, **_OPTIONS)(func)

    def njit_inline(func):
        """A small allocation-free kernel, inlined into its numba callers (still callable from Python)."""
        return _numba.njit(inline="always", **_NO_NRT, **_OPTIONS)(func)

    def njit_step(func):
        """A large allocation-free kernel called from several compiled loops (a controller or a
        plant step): compiled once per process and signature, then linked into every caller.

        Not ``inline="always"``: numba inlines at its IR level, so every caller re-typed and
        re-compiled the whole step (the controller's closed loop took 95 s of CPU to compile,
        the real-time update 73 s more, the omni closed loop 165 s; measured with numba 0.68,
        30 s each as one shared step). Not cached: a step loaded from the disk cache is object
        code, which LLVM cannot inline into a caller compiled later, and a batch with the step
        behind a call ran 2x slower per axis-step; compiled in the process, its LLVM IR is
        linked into the caller and inlined there (the same speed as IR inlining, measured).
        Callers that are cached carry their linked copy, so a warm cache compiles nothing.
        """
        return _numba.njit(**_NO_NRT, **_UNCACHED)(func)

    def njit_closure(func):
        """A jitted closure, not cached: numba's cache key would not include the values it
        closes over. Those are compile-time constants of the code it calls (``has``)."""
        return _numba.njit(**_UNCACHED)(func)

    prange = _numba.prange
except ImportError:  # pragma: no cover
    JIT = False

    def njit(func):
        return func

    njit_parallel = njit_kernel = njit_inline = njit_closure = njit_step = njit
    prange = range

# A kernel's *structure* is an int of bits, each a discrete choice of its
# configuration (a law in use, a fade present ...; the controller's and the
# plant's bits are defined with them). A batch passes it from a jitted closure
# (``njit_closure``), where numba types it as a literal: a compile-time constant,
# so the batch's kernel is compiled without the code its configuration never
# runs. GENERIC: every choice is read from the parameters at run time (one
# kernel for all configurations). A Python int on purpose: a kernel that leaves
# its ``structure=GENERIC`` default out (plant_step's callers) gets it typed
# prefer-literal (numba's resolve_value_type_prefer_literal for an omitted
# argument), so ``structure < 0`` folds and only the run-time branches are
# compiled. ``np.int64(-1)``, never a literal, would spare the two call sites that
# need a run-time int their conversion, but compiles both branches there (tried:
# the cold test command took 613 s, against 590 s for this on the same day; within
# the machine's run-to-run spread, so no gain was shown either way).
GENERIC = -1


@njit_inline
def has(structure, bit, runtime):
    """Whether a structural choice is on: its bit of ``structure``, or ``runtime`` if GENERIC."""
    return runtime if structure < 0 else (structure >> bit) & 1 == 1


_ENTRY_POINTS: dict = {}


def entry_point(kernel, *args):
    """``kernel``'s compiled specialisation for the types of ``args``, to be called with arguments of
    exactly those types, without numba's dispatcher.

    The dispatcher types every argument on every call: a structured array by a fingerprint
    lookup (about 0.3-0.5 us per record array), a recarray by Python-level ``typeof`` (5 us),
    where a plain float array has a C fast path. Per-period callers from Python (the real-time
    update, the simulated base's step, the identification kernels) call the entry point of the
    one specialisation their arguments have. Looked up once per process and signature (finding
    it costs about 0.7 ms). Without numba, or for a plain Python function: ``kernel`` itself.
    """
    if not JIT or not hasattr(kernel, "compile"):
        return kernel
    from numba import typeof
    key = (kernel, tuple(typeof(a) for a in args))
    if key not in _ENTRY_POINTS:
        _ENTRY_POINTS[key] = kernel.compile(key[1])
    return _ENTRY_POINTS[key]


def entry_array(a):
    """``a`` as the array type an entry point's float arguments were compiled for: C-contiguous and
    writeable (a copy only when it is not; an entry point called with another array type is
    undefined behaviour, not an error)."""
    import numpy as np
    return a if a.flags.c_contiguous and a.flags.writeable else np.array(a, dtype=np.float64)


__all__ = ["GENERIC", "JIT", "entry_array", "entry_point", "has", "njit", "njit_closure", "njit_inline", "njit_kernel",
           "njit_parallel", "prange"]
