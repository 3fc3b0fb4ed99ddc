"""First use of a backend's numba-compiled kernel: announce it, and say what the time was.

numba compiles a kernel on its first call in an environment (and caches it on disk); later
processes load it from the cache. Either happens inside the first solve of a process, so that
solve's time is not a solve time: the user is told before (stderr) and the solution says after.
"""
from __future__ import annotations

import sys

__all__ = ["announce_first_use", "first_use_note"]


def announce_first_use(name: str, kernel) -> bool:
    """True (and a message on stderr) if ``kernel`` is not loaded yet in this process."""
    # a plain function (NUMBA_DISABLE_JIT=1: the kernel runs as Python) has nothing to load
    if kernel is None or getattr(kernel, "signatures", True):
        return False
    sys.stderr.write(f"sdmpc: the {name} backend loads its numba kernel now; the first use in an "
                     f"environment compiles it (about 30-60 s, once; cached afterwards)\n")
    sys.stderr.flush()
    return True


def first_use_note(name: str, kernel, seconds: float) -> str:
    """The note a first solve carries: compiled or loaded from the cache, and the time."""
    compiled = any(kernel.stats.cache_misses.values())
    what = "compiled" if compiled else "loaded from numba's cache"
    return (f"first {name} solve of this process: its kernel was {what} within it "
            f"({seconds:.1f} s wall time in all; not a solve time)")
