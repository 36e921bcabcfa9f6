"""Where the bundled URDF and worlds live, both in a source checkout and in an installed wheel."""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    """The bundled folder ``name``: inside the wheel (``tb_explore/data``) or the checkout root."""
    installed = _PACKAGE / "data" / name
    if installed.is_dir():
        return installed
    return _PACKAGE.parent / name


def urdf_dir() -> Path:
    """Folder of the bundled robot description."""
    return _data_dir("urdf")


def worlds_dir() -> Path:
    """Folder of the bundled SDF worlds."""
    return _data_dir("worlds")


def default_urdf() -> Path:
    """The bundled TurtleBot 2 URDF."""
    return urdf_dir() / "turtlebot2.urdf"


def bundled_worlds() -> list[str]:
    """Names of the bundled worlds (file names without suffix), sorted."""
    return sorted(p.stem for p in worlds_dir().glob("*.sdf"))
