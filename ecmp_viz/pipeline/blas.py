"""One BLAS thread per analysis worker process.

The analysis works on small matrices (8 × 8 bases, 38 × 12 LPs): OpenBLAS' own
threads never speed it up, but each worker of ``analyze_log``'s pool inherits the
parent's thread pool (one thread per core), so on a 2-core machine two workers run
four BLAS threads that wake and spin on every call. :func:`single_threaded_blas`
(the pool's initializer) sets every OpenBLAS loaded in the process (numpy's and
scipy's wheels each ship one) to one thread. The results do not change (the
same kernels on one thread: ``benchmarks/analyze.py`` and tests/test_coherent.py
compare them); where no OpenBLAS is found (another BLAS, another OS) it does nothing.
"""

from __future__ import annotations

import ctypes
import re
from pathlib import Path

_MAPS = Path("/proc/self/maps")
#: The thread-count setters of the OpenBLAS builds in use (plain, scipy-openblas 32/64).
_SETTERS = (
    "openblas_set_num_threads",
    "scipy_openblas_set_num_threads",
    "scipy_openblas_set_num_threads64_",
    "openblas_set_num_threads64_",
)


def _loaded_openblas() -> list[str]:
    try:
        text = _MAPS.read_text()
    except OSError:
        return []
    return sorted(set(re.findall(r"(/\S*openblas\S*\.so[^\s]*)", text)))


def blas_threads(n: int | None = None) -> list[int]:
    """Each loaded OpenBLAS's thread count, after setting it to ``n`` (None: unchanged)."""
    counts = []
    for path in _loaded_openblas():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _SETTERS:
            setter = getattr(lib, name, None)
            getter = getattr(lib, name.replace("set_num", "get_num"), None)
            if setter is not None and getter is not None:
                if n is not None:
                    setter(int(n))
                counts.append(int(getter()))
                break
    return counts


def single_threaded_blas() -> int:
    """Set each loaded OpenBLAS to one thread (``analyze_log``'s pool initializer);
    returns how many were set."""
    return len(blas_threads(1))
