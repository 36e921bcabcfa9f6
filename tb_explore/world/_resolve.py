"""Finding the files an SDF world refers to: model:// URIs, file:// URIs, plain paths.

Gazebo looks models up on GAZEBO_MODEL_PATH (plus ~/.gazebo/models); a model folder holds a
``model.config`` that names the SDF file (``model.sdf`` when the config is missing).
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import unquote

from tb_explore.errors import WorldError
from tb_explore.world._sdf_text import read_xml, text_of

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://(.*)$", re.DOTALL)


def default_model_path() -> tuple[Path, ...]:
    """GAZEBO_MODEL_PATH (os.pathsep-separated, in order) followed by ~/.gazebo/models."""
    out: list[Path] = []
    for part in os.environ.get("GAZEBO_MODEL_PATH", "").split(os.pathsep):
        if part.strip():
            out.append(Path(part.strip()).expanduser())
    out.append(Path("~/.gazebo/models").expanduser())
    return tuple(out)


def normalise_model_path(model_path: Sequence[str | os.PathLike[str]] | None) -> tuple[Path, ...]:
    """The model path as Paths (the default when ``None``); a bare string is one folder."""
    if model_path is None:
        return default_model_path()
    if isinstance(model_path, (str, os.PathLike)):
        model_path = [model_path]
    return tuple(Path(p).expanduser() for p in model_path if str(p).strip())


def split_uri(uri: str) -> tuple[str, str]:
    """(scheme, rest) of a URI; scheme '' for a plain path."""
    match = _SCHEME.match(uri.strip())
    if match:
        return match.group(1).lower(), unquote(match.group(2))
    return "", uri.strip()


def _is_file(path: Path) -> bool:
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def _is_dir(path: Path) -> bool:
    try:
        return path.is_dir()
    except (OSError, ValueError):
        return False


def resolve_file(uri: str, base_dirs: Sequence[Path], model_path: Sequence[Path]) -> Path | None:
    """The existing file a mesh URI names, or None.

    ``model://NAME/rest`` and ``package://NAME/rest`` look for ``NAME/rest`` on the model
    path; ``file://`` and plain paths are absolute or relative to one of ``base_dirs`` (the
    referring file's folder first).
    """
    scheme, rest = split_uri(uri)
    if not rest:
        return None
    if scheme in ("model", "package"):
        rel = rest.lstrip("/")
        for root in model_path:
            cand = root / rel
            if _is_file(cand):
                return cand
        return None
    if scheme not in ("", "file"):
        return None  # http(s), fuel ...: never fetched
    if scheme == "file" and rest.startswith("/"):
        path = Path(rest)
        return path if _is_file(path) else None
    path = Path(rest).expanduser()
    if path.is_absolute():
        return path if _is_file(path) else None
    for base in base_dirs:
        cand = base / path
        if _is_file(cand):
            return cand
    return None


def _config_sdf(model_dir: Path) -> Path | None:
    """The SDF file a model folder's model.config names (highest version), else model.sdf."""
    config = model_dir / "model.config"
    if _is_file(config):
        try:
            root = read_xml(config, what="model.config")
        except WorldError:
            root = None
        if root is not None:
            best: tuple[tuple[int, ...], Path] | None = None
            for elem in root.iter("sdf"):
                name = text_of(elem)
                if not name:
                    continue
                version = tuple(int(v) for v in re.findall(r"\d+", elem.get("version", "0")))
                cand = model_dir / name
                if _is_file(cand) and (best is None or version > best[0]):
                    best = (version, cand)
            if best is not None:
                return best[1]
    fallback = model_dir / "model.sdf"
    return fallback if _is_file(fallback) else None


def resolve_model(uri: str, base_dirs: Sequence[Path], model_path: Sequence[Path]) -> Path | None:
    """The SDF file of an ``<include><uri>``: a model folder (via model.config) or an SDF file."""
    scheme, rest = split_uri(uri)
    if not rest:
        return None
    candidates: list[Path] = []
    if scheme == "model":
        rel = rest.strip("/")
        candidates = [root / rel for root in model_path]
    elif scheme in ("", "file"):
        path = Path(rest).expanduser()
        if path.is_absolute():
            candidates = [path]
        else:
            candidates = [base / path for base in base_dirs] + [root / path for root in model_path]
    for cand in candidates:
        if _is_dir(cand):
            found = _config_sdf(cand)
            if found is not None:
                return found
        elif _is_file(cand):
            return cand
    return None


def model_name_of_uri(uri: str) -> str:
    """The model name a URI points at (``model://foo/bar`` -> ``foo``; a path -> its stem)."""
    scheme, rest = split_uri(uri)
    parts = [p for p in re.split(r"[\\/]", rest) if p]
    if not parts:
        return ""
    if scheme == "model":
        return parts[0]
    last = parts[-1]
    if last.endswith((".sdf", ".world")):
        return parts[-2] if len(parts) > 1 else Path(last).stem
    return last
