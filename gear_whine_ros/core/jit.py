"""How the physics kernel is compiled (numba), in one place.

* ``cache=True``: the machine code is cached beside the sources, so a second process
  starts in well under a second instead of compiling for several seconds.
* ``_nrt=False``: these functions allocate nothing, and without the runtime the
  atomic reference counting of every array argument at each inner call disappears;
  it cost 10x the arithmetic (measured 82 ns vs 8 ns per call).
* fast-math without the no-NaN/no-inf assumptions, so a NaN still propagates to the
  checks outside the kernel; ``error_model="numpy"`` drops the zero-division checks.
* ``nogil=True``: compiled code touches no Python object, so it lets go of the GIL;
  a node's DDS threads and timers run while its physics or controller computes.
"""

import hashlib
from pathlib import Path

from numba import njit

FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}

kernel_jit = njit(cache=True, _nrt=False, fastmath=FAST, error_model="numpy", nogil=True)

# The right-hand side and its helpers, called four times per RK4 step: numba compiles
# each function on its own and LLVM does not inline across them; numba's IR inlining
# into the step does: about 15 % more kernel speed at the default step (bench/plant.py),
# for about 2 s more of first compilation.
kernel_inline = njit(cache=True, _nrt=False, fastmath=FAST, error_model="numpy",
                     nogil=True, inline="always")


# numba's cache is checked against the file of each function only, not against the
# functions it calls or inlines (compiled into it): after an edit to friction.py the
# kernel would keep running the old friction. So the cached code is dropped whenever
# source of the package changed, keyed by a hash of all of them (cheap: about 1 ms; a
# list of "the compiled files" would go stale itself).
_PACKAGE = Path(__file__).resolve().parents[1]  # the package: core/ is one of its folders
_COMPILED_SOURCES = ("**/*.py",)
_STAMP = "numba-sources.sha256"


def drop_stale_numba_cache(package: Path = _PACKAGE) -> bool:
    """Delete cached machine code if the compiled sources changed; True if it did."""
    sources = sorted({f for pattern in _COMPILED_SOURCES for f in package.glob(pattern)})
    digest = hashlib.sha256(b"".join(f.read_bytes() for f in sources)).hexdigest()
    stamp = package / "__pycache__" / _STAMP
    try:
        if stamp.is_file() and stamp.read_text() == digest:
            return False
        for cache in {f.parent / "__pycache__" for f in sources}:
            for entry in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
                entry.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        return False  # a read-only install: its sources cannot change either
    return True


drop_stale_numba_cache()
