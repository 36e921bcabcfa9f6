"""Finding the files an SDF world refers to: model:// URIs, file:// URIs, Fuel URLs, paths.

Gazebo classic looks models up on GAZEBO_MODEL_PATH (plus ~/.gazebo/models), gz-sim on
GZ_SIM_RESOURCE_PATH (IGN_GAZEBO_RESOURCE_PATH before Garden); a model folder holds a
``model.config`` that names the SDF file (``model.sdf`` when the config is missing). A Fuel
URL (``https://fuel.gazebosim.org/1.0/OWNER/models/NAME[/VERSION]``) is never downloaded: it
is looked up in the local Fuel cache (GZ_FUEL_CACHE_PATH, ~/.gz/fuel, ~/.ignition/fuel), where
gz-fuel-tools keeps ``HOST/OWNER/models/NAME/VERSION/``; the stock "Ground Plane" and "Sun"
are built in (:func:`fuel_builtin`).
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


MODEL_PATH_VARIABLES = ("GAZEBO_MODEL_PATH", "GZ_SIM_RESOURCE_PATH", "IGN_GAZEBO_RESOURCE_PATH")
FUEL_CACHE_VARIABLES = ("GZ_FUEL_CACHE_PATH", "IGN_FUEL_CACHE_PATH")
# Stock Fuel models tb_explore provides itself: their normalised name -> the built-in name.
_FUEL_BUILTINS = {"groundplane": "ground_plane", "sun": "sun"}
_FUEL_URL = re.compile(r"^([^/]+)/(?:\d+\.\d+/)?([^/]+)/models/([^/]+)(?:/([^/]+))?/?$")


def default_model_path() -> tuple[Path, ...]:
    """The folders of GAZEBO_MODEL_PATH, GZ_SIM_RESOURCE_PATH and IGN_GAZEBO_RESOURCE_PATH
    (each os.pathsep-separated, in that order), then ~/.gazebo/models."""
    out: list[Path] = []
    for variable in MODEL_PATH_VARIABLES:
        for part in os.environ.get(variable, "").split(os.pathsep):
            path = Path(part.strip()).expanduser()
            if part.strip() and path not in out:
                out.append(path)
    out.append(Path("~/.gazebo/models").expanduser())
    return tuple(out)


def search_path(extra: Sequence[str | os.PathLike[str]] = ()) -> tuple[Path, ...]:
    """The model path of a run: ``extra`` folders (``--model-path``) first, then the default."""
    first = tuple(Path(p).expanduser() for p in extra if str(p).strip())
    return first + tuple(p for p in default_model_path() if p not in first)


def _fuel_parts(uri: str) -> tuple[str, str, str, str] | None:
    """(host, owner, model name, version or '') of a Fuel model URL, else None."""
    scheme, rest = split_uri(uri)
    if scheme not in ("http", "https"):
        return None
    match = _FUEL_URL.match(rest.strip())
    if match is None:
        return None
    host, owner, name, version = match.groups()
    return host, owner, name, version or ""


def _fuel_file(uri: str) -> Path | None:
    """The cached copy of a file inside a Fuel model (``.../models/NAME/VERSION/files/REST``)."""
    _, rest = split_uri(uri)
    head, sep, tail = rest.partition("/files/")
    if not sep or not tail:
        return None
    folder = _fuel_model_dir(f"https://{head}")
    if folder is None:
        return None
    cand = folder / tail
    return cand if _is_file(cand) else None


def fuel_builtin(uri: str) -> str | None:
    """The built-in model name ('ground_plane', 'sun') a Fuel URL stands for, else None."""
    parts = _fuel_parts(uri)
    if parts is None:
        return None
    key = re.sub(r"[\s_-]+", "", parts[2]).lower()
    return _FUEL_BUILTINS.get(key)


def fuel_cache_roots() -> tuple[Path, ...]:
    """Where gz-fuel-tools caches downloaded models, in lookup order."""
    out = [Path(os.environ[v]).expanduser() for v in FUEL_CACHE_VARIABLES if os.environ.get(v)]
    out += [Path("~/.gz/fuel").expanduser(), Path("~/.ignition/fuel").expanduser()]
    return tuple(out)


def _version_key(path: Path) -> tuple[int, str]:
    return (int(path.name), "") if path.name.isdigit() else (-1, path.name)


def _fuel_model_dir(uri: str) -> Path | None:
    """The cached folder of a Fuel model URL (the version asked for, else the newest)."""
    parts = _fuel_parts(uri)
    if parts is None:
        return None
    host, owner, name, version = parts
    for root in fuel_cache_roots():
        for owner_dir in dict.fromkeys((owner, owner.lower())):
            for name_dir in dict.fromkeys((name, name.lower())):
                base = root / host / owner_dir / "models" / name_dir
                if not _is_dir(base):
                    continue
                if version and version != "tip":
                    cand = base / version
                    if _is_dir(cand):
                        return cand
                    continue
                versions = sorted((p for p in base.iterdir() if _is_dir(p)), key=_version_key)
                if versions:
                    return versions[-1]
    return None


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


def _beside(base_dirs: Sequence[Path], levels: int = 2) -> list[Path]:
    """The referring file's folder and its parents (``levels`` up): model folders shipped
    beside the file that uses them (a house model that carries its furniture models)."""
    out: list[Path] = []
    for base in base_dirs:
        for folder in (base, *list(base.parents)[:levels]):
            if folder not in out:
                out.append(folder)
    return out


def resolve_file(uri: str, base_dirs: Sequence[Path], model_path: Sequence[Path]) -> Path | None:
    """The existing file a mesh URI names, or None.

    ``model://NAME/rest`` and ``package://NAME/rest`` look for ``NAME/rest`` on the model
    path, then beside the referring file (its folder and two parents); ``file://`` and plain
    paths are absolute or relative to one of ``base_dirs`` (the referring file's folder
    first); a Fuel file URL is looked up in the local Fuel cache.
    """
    scheme, rest = split_uri(uri)
    if not rest:
        return None
    if scheme in ("model", "package"):
        rel = rest.lstrip("/")
        for root in (*model_path, *_beside(base_dirs)):
            cand = root / rel
            if _is_file(cand):
                return cand
        return None
    if scheme in ("http", "https"):
        return _fuel_file(uri)  # never fetched: the local Fuel cache or nothing
    if scheme not in ("", "file"):
        return None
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
    if scheme in ("http", "https"):
        found = _fuel_model_dir(uri)
        candidates = [found] if found is not None else []
    elif scheme == "model":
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
