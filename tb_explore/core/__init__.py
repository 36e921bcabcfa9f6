"""The numeric core: pure functions over numpy arrays and one small stateful mapper.

Dependencies: numpy, numba (the compiled kernels, ``_*_kernel*.py``, each checked against the
numpy formulation it reproduces) and PyYAML (map_server files). The core never imports
pybullet, matplotlib or the sim, viz and trial layers (``tests/test_layering.py``).

numba compiles the kernels on their first call and keeps them in its cache (``__pycache__``
beside the sources, or ``NUMBA_CACHE_DIR``): the first run after an install or an upgrade
spends 10-20 s compiling. :func:`announce_kernel_compile` says so, once, when the cache is
cold.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from types import ModuleType

_checked = False  # the first call of announce_kernel_compile in a process decides

COMPILE_NOTICE = "compiling the numba kernels once, 10-20 s (the first run after install)"


def core_kernel_modules() -> list[ModuleType]:
    """The core's modules of compiled kernels (importing them compiles nothing)."""
    from tb_explore.core import (
        _astar_kernel,
        _endpoint_kernel,
        _frontier_kernel,
        _grid_kernels,
        _scanmatch_kernel,
    )

    return [_astar_kernel, _endpoint_kernel, _frontier_kernel, _grid_kernels, _scanmatch_kernel]


def cached_kernel_counts(modules: Iterable[ModuleType]) -> tuple[int, int] | None:
    """(kernels with an entry in numba's cache for their current source, all cached kernels)
    over the public ``@njit(cache=True)`` functions defined in ``modules``; None when numba's
    cache cannot be inspected (another numba version: then nothing is announced).

    A private kernel (``_name``) is a helper of the others: numba compiles it into its
    callers, and gives it a cache entry of its own only when it compiles it through its own
    dispatcher, so whether it has one says nothing about whether its callers are cached."""
    try:
        from numba.core.dispatcher import Dispatcher

        found = total = 0
        for module in modules:
            for obj in vars(module).values():
                if not isinstance(obj, Dispatcher) or obj.py_func.__module__ != module.__name__:
                    continue
                if obj.py_func.__name__.startswith("_"):
                    continue
                index = getattr(getattr(obj, "_cache", None), "_cache_file", None)
                if index is None:  # cache=False
                    continue
                total += 1
                found += bool(index._load_index())  # empty when missing or for older source
    except Exception:  # numba's cache layout is private: never let it break a run
        return None
    return found, total


def announce_kernel_compile(
    modules: Iterable[ModuleType] | None = None, logger: logging.Logger | None = None
) -> bool:
    """Log :data:`COMPILE_NOTICE` at WARNING when none of the kernels of ``modules`` (default:
    the core's) is in numba's cache; True when it logged. Only the first call in a process
    looks (later calls return False at once), so callers may call it freely.

    "None cached" is the first run after an install (or after every kernel's source
    changed); a kernel that a run never calls stays uncached without making later runs
    announce anything.
    """
    global _checked
    if _checked:
        return False
    _checked = True
    counts = cached_kernel_counts(core_kernel_modules() if modules is None else modules)
    if counts is None or counts[1] == 0 or counts[0] > 0:
        return False
    (logger or logging.getLogger("tb_explore")).warning(COMPILE_NOTICE)
    return True
