"""The first-run notice: announced once when numba's cache holds none of the kernels."""

import subprocess
import sys
import textwrap

KERNEL = """
from numba import njit


@njit(cache=True)
def add_one(x):
    return x + 1


@njit
def not_cached(x):
    return x
"""

SCRIPT = textwrap.dedent(
    """
    import logging, sys
    sys.path.insert(0, sys.argv[1])
    import kern
    import tb_explore.core as core
    logging.basicConfig(format="%(message)s")
    before = core.cached_kernel_counts([kern])
    first = core.announce_kernel_compile([kern])
    second = core.announce_kernel_compile([kern])
    kern.add_one(1)
    print(before, first, second, core.cached_kernel_counts([kern]))
    """
)


def _run(tmp_path):
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    return subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=True,
    )


def test_cold_cache_is_announced_once_and_a_warm_one_never(tmp_path):
    """A cold cache logs the notice once per process; after a compile nothing is logged."""
    (tmp_path / "kern.py").write_text(KERNEL)
    cold = _run(tmp_path)
    assert cold.stdout.split() == ["(0,", "1)", "True", "False", "(1,", "1)"]
    assert cold.stderr.count("compiling the numba kernels once") == 1
    warm = _run(tmp_path)
    assert warm.stdout.split() == ["(1,", "1)", "False", "False", "(1,", "1)"]
    assert "compiling" not in warm.stderr
