"""The dependency direction of DESIGN.md holds: the core never pulls in pybullet or matplotlib."""

import subprocess
import sys

import pytest

PURE_MODULES = [
    "tb_explore.msgs",
    "tb_explore.config",
    "tb_explore.core.depth",
    "tb_explore.core.grid",
    "tb_explore.core.frontier",
    "tb_explore.core.planning",
    "tb_explore.core.mapserver",
    "tb_explore.world.sdf",
    "tb_explore.world.truth",
    "tb_explore.control.motion",
    "tb_explore.control.governor",
    "tb_explore.control.random_walk",
    "tb_explore.control.frontier_explorer",
]


@pytest.mark.parametrize("module", PURE_MODULES)
def test_pure_module_imports_neither_pybullet_nor_matplotlib(module):
    """Importing a core/control/world module loads neither pybullet nor matplotlib."""
    code = (
        f"import sys, {module}; "
        "bad = [m for m in ('pybullet', 'matplotlib') if m in sys.modules]; "
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
