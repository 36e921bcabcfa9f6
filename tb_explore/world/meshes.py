"""Mesh files (COLLADA, STL, OBJ) read into plain vertex and face arrays, as Gazebo reads them.

``load_mesh`` returns the triangles of a mesh file in metres, in the geometry's own frame,
with the SDF ``<scale>`` applied; the simulator and the ground truth build their shapes from
these arrays, so PyBullet is never handed a mesh file.

- COLLADA (.dae, read by trimesh with pycollada): every node of the visual scene is placed by
  its transform and the whole scene is multiplied by ``<unit meter=...>``. ``<up_axis>`` is
  read and, like Gazebo's loader, not applied: the file's z is up whatever it declares.
- STL (.stl, binary and ASCII) and Wavefront OBJ (.obj) are taken as metres, Z up.
- Material colours are kept as per-face groups; textures are left out.

Each file is converted once and kept in a cache keyed by its bytes (``cache_dir``); a hit
reads a ``.npz`` and does not import trimesh. Anything wrong with a file (unknown format,
malformed or truncated, no faces, too large, non-finite vertices) raises ``MeshError`` with
one line naming the file; no exception of the readers escapes.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import math
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from tb_explore.errors import WorldError

if TYPE_CHECKING:
    import trimesh

log = logging.getLogger(__name__)

MAX_FILE_BYTES = 200 * 1024 * 1024  # [bytes] a larger mesh file is refused
MAX_FACES = 2_000_000  # a mesh with more triangles is refused
CONVERTER_VERSION = 1  # part of the cache key: bump when the conversion changes
FORMATS = {".dae": "dae", ".stl": "stl", ".obj": "obj"}  # suffix -> trimesh file type
_FORMAT_NAMES = {"dae": "COLLADA", "stl": "STL", "obj": "OBJ"}

UNCOLOURED = (0.7, 0.7, 0.7, 1.0)  # faces without a material where others have one (SDF grey)

Rgba = tuple[float, float, float, float]


class MeshError(WorldError):
    """A mesh file cannot be read: one line naming the file and the problem."""


class _BadMeshError(Exception):
    """A problem found in the reader's output; ``_convert`` names the file."""


@dataclass(frozen=True)
class MeshData:
    """The triangles of one mesh file, ready for a physics or a ground-truth shape."""

    vertices: np.ndarray  # (N, 3) float64 [m], geometry frame, Z up, unit and scale applied
    faces: np.ndarray  # (M, 3) int32 indices into vertices
    colors: tuple[tuple[Rgba, np.ndarray], ...] = ()  # (rgba 0..1, face indices); () if none


def cache_dir() -> Path:
    """The folder of converted meshes: ``$TB_EXPLORE_CACHE/meshes``, else
    ``$XDG_CACHE_HOME/tb_explore/meshes``, else ``~/.cache/tb_explore/meshes``."""
    root = os.environ.get("TB_EXPLORE_CACHE")
    if root:
        return Path(root) / "meshes"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "tb_explore" / "meshes"


def load_mesh(
    path: str | os.PathLike, scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
) -> MeshData:
    """The triangles of the mesh file ``path`` [m], multiplied by ``scale`` (SDF ``<scale>``).

    Raises ``MeshError`` (one line) when the file cannot be read or is not a usable mesh.
    """
    p = Path(path)
    factors = _check_scale(p, scale)
    fmt = FORMATS.get(p.suffix.lower())
    if fmt is None:
        known = ", ".join(FORMATS)
        raise MeshError(f"mesh file '{p}': format '{p.suffix}' is not supported ({known})")
    data = _read_bytes(p)
    extra = _material_files(p, data) if fmt == "obj" else {}
    key = _cache_key(data, fmt, extra)
    arrays = _cache_read(key)
    if arrays is None:
        arrays = _convert(p, data, fmt, extra)
        _cache_write(key, arrays)
    vertices, faces, color_rgba, color_index = arrays
    return _finish(vertices, faces, color_rgba, color_index, factors)


def _check_scale(p: Path, scale: tuple[float, float, float]) -> np.ndarray:
    """``scale`` as three finite, non-zero factors."""
    try:
        factors = np.array([float(s) for s in scale], dtype=np.float64)
    except (TypeError, ValueError):
        raise MeshError(f"mesh file '{p}': scale {scale!r} is not 3 numbers") from None
    if factors.shape != (3,) or not np.all(np.isfinite(factors)) or np.any(factors == 0.0):
        raise MeshError(f"mesh file '{p}': scale {tuple(scale)} must be 3 finite non-zero numbers")
    return factors


def _read_bytes(p: Path) -> bytes:
    """The file's bytes, refusing a missing, unreadable or oversized file."""
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise MeshError(
                f"mesh file '{p}' is {size / 1e6:.0f} MB, more than the "
                f"{MAX_FILE_BYTES / 1e6:.0f} MB limit"
            )
        with open(p, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise MeshError(f"mesh file '{p}' cannot be read: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE_BYTES:
        raise MeshError(f"mesh file '{p}' is larger than the {MAX_FILE_BYTES / 1e6:.0f} MB limit")
    if not data or data.isspace():
        raise MeshError(f"mesh file '{p}' is empty")
    return data


def _material_files(p: Path, data: bytes) -> dict[str, bytes]:
    """The ``.mtl`` file an OBJ names (its first ``mtllib``, as trimesh reads it), by name;
    {} when there is none or it cannot be read (the mesh is then uncoloured)."""
    at = data.find(b"mtllib")
    if at < 0:
        return {}
    end = data.find(b"\n", at)
    name = data[at + 6 : end if end >= 0 else len(data)].decode("utf-8", "replace").strip()
    if not name.lower().endswith(".mtl"):
        return {}
    try:
        file = p.parent / name
        if file.stat().st_size > MAX_FILE_BYTES:
            return {}
        return {name: file.read_bytes()}
    except OSError:
        return {}


# ----------------------------------------------------------------------------- the cache

_Arrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # vertices, faces, rgba, face rgba


def _cache_key(data: bytes, fmt: str, extra: dict[str, bytes]) -> str:
    """sha256 of the converter version, the format, the file and the files it names."""
    digest = hashlib.sha256(f"tb_explore mesh v{CONVERTER_VERSION} {fmt}\n".encode())
    digest.update(hashlib.sha256(data).digest())
    for name in sorted(extra):
        digest.update(name.encode() + b"\0" + hashlib.sha256(extra[name]).digest())
    return digest.hexdigest()


def _cache_read(key: str) -> _Arrays | None:
    """The converted arrays stored under ``key``, or None (absent or unreadable)."""
    file = cache_dir() / f"{key}.npz"
    try:
        with np.load(file, allow_pickle=False) as npz:
            arrays = (npz["vertices"], npz["faces"], npz["color_rgba"], npz["color_index"])
    except FileNotFoundError:
        return None
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        log.debug("mesh cache %s unreadable (%s): converting again", file, exc)
        return None
    vertices, faces, rgba, index = arrays
    if (
        vertices.ndim != 2
        or vertices.shape[1:] != (3,)
        or faces.ndim != 2
        or faces.shape[1:] != (3,)
        or index.shape != (len(faces),)
    ):
        log.debug("mesh cache %s has unexpected shapes: converting again", file)
        return None
    return arrays


def _cache_write(key: str, arrays: _Arrays) -> None:
    """Store ``arrays`` under ``key`` atomically; a cache that cannot be written is skipped."""
    folder = cache_dir()
    vertices, faces, rgba, index = arrays
    tmp = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{key[:16]}-", suffix=".npz.tmp", dir=folder)
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, vertices=vertices, faces=faces, color_rgba=rgba, color_index=index)
        os.replace(tmp, folder / f"{key}.npz")
        tmp = None
    except OSError as exc:
        log.debug("mesh cache not written in %s: %s", folder, exc)
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


# ----------------------------------------------------------------------------- conversion


def _convert(p: Path, data: bytes, fmt: str, extra: dict[str, bytes]) -> _Arrays:
    """Read ``data`` with trimesh into metre, Z-up arrays (no SDF scale yet). ``extra``:
    the only other files the reader is given (an OBJ's materials; never textures)."""
    meter = 1.0
    if fmt == "dae":
        meter = _collada_meter(p, data)
    try:
        import trimesh  # here, not at the top: it costs ~1 s and a cache hit skips it

        scene = trimesh.load(
            io.BytesIO(data),
            file_type=fmt,
            force="scene",
            process=False,
            resolver=_resolver(trimesh, extra),
        )
        vertices, faces, rgba, index = _flatten(scene)
    except _BadMeshError as exc:
        raise MeshError(f"mesh file '{p}' {exc}") from None
    except RecursionError:
        raise MeshError(f"mesh file '{p}' is nested too deeply to be read") from None
    except MemoryError:
        raise MeshError(f"mesh file '{p}' is too large to be read") from None
    except Exception as exc:  # any failure of the readers means a bad file
        why = f"{type(exc).__name__}: {_one_line(exc)}"
        raise MeshError(f"mesh file '{p}' cannot be read as {_FORMAT_NAMES[fmt]} ({why})") from None
    if len(faces) == 0:
        raise MeshError(f"mesh file '{p}' has no faces")
    if len(faces) > MAX_FACES:
        raise MeshError(f"mesh file '{p}' has more than the {MAX_FACES} faces limit")
    vertices = vertices * meter
    if not np.all(np.isfinite(vertices)):
        raise MeshError(f"mesh file '{p}' has non-finite vertices")
    arrays = _clean(vertices, faces, rgba, index)
    if len(arrays[1]) == 0:
        raise MeshError(f"mesh file '{p}' has only degenerate faces")
    return arrays


def _resolver(trimesh: ModuleType, files: dict[str, bytes]) -> trimesh.resolvers.Resolver:
    """A trimesh resolver that serves ``files`` and nothing else."""

    class Only(trimesh.resolvers.Resolver):
        def __init__(self) -> None:
            self.files = files

        def get(self, key: str) -> bytes:
            if key not in self.files:
                raise OSError(f"'{key}' is not read")
            return self.files[key]

        def write(self, name: str, data: bytes) -> None:
            raise OSError("read only")

        def namespaced(self, namespace: str) -> Only:
            return self

        def keys(self) -> list[str]:
            return list(self.files)

    return Only()


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def _collada_meter(p: Path, data: bytes) -> float:
    """The ``<unit meter=...>`` of a COLLADA file (1 when absent), read from its ``<asset>``.

    The hardened parser stops at the end of ``<asset>`` (the first child, in valid files); it
    also refuses entity declarations, which can only come before the root element.
    """
    from defusedxml import DefusedXmlException
    from defusedxml.ElementTree import iterparse

    meter = 1.0
    depth = 0
    seen = False  # Gazebo takes the first <unit> of the <asset>
    try:
        for event, elem in iterparse(io.BytesIO(data), events=("start", "end")):
            local = elem.tag.rsplit("}", 1)[-1]
            if event == "start":
                depth += 1
                if depth == 1 and local != "COLLADA":
                    raise MeshError(f"mesh file '{p}' is not COLLADA (root <{local}>)")
                continue
            depth -= 1
            if local == "unit" and depth == 2 and not seen and elem.get("meter") is not None:
                meter = _meter_value(p, elem.get("meter", ""))
                seen = True
            if depth == 1 and local == "asset":
                break
            if depth >= 1:
                elem.clear()  # a file without <asset> is read to its end: keep no tree
    except MeshError:
        raise
    except DefusedXmlException:
        raise MeshError(f"mesh file '{p}' declares XML entities (refused)") from None
    except Exception as exc:  # expat errors: malformed or truncated XML
        raise MeshError(f"mesh file '{p}' is not valid XML: {_one_line(exc)}") from None
    return meter


def _meter_value(p: Path, text: str) -> float:
    try:
        meter = float(text)
    except ValueError:
        raise MeshError(f"mesh file '{p}': <unit meter='{text[:40]}'> is not a number") from None
    if not math.isfinite(meter) or meter <= 0.0:
        raise MeshError(f"mesh file '{p}': <unit meter='{text[:40]}'> must be positive")
    return meter


def _flatten(scene: trimesh.Scene) -> _Arrays:
    """All triangles of a trimesh scene in its base frame, with a colour index per face."""
    parts_v: list[np.ndarray] = []
    parts_f: list[np.ndarray] = []
    parts_c: list[np.ndarray] = []
    palette: dict[Rgba, int] = {}
    offset = count = 0
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        geom = scene.geometry.get(name)
        faces = getattr(geom, "faces", None)
        if faces is None or len(faces) == 0:
            continue  # points, paths, empty geometries
        v = np.asarray(geom.vertices, dtype=np.float64)
        v = v @ np.asarray(transform[:3, :3], dtype=np.float64).T + transform[:3, 3]
        f = np.asarray(faces, dtype=np.int64)
        if f.min() < 0 or f.max() >= len(v):
            raise _BadMeshError("has a face with a vertex that does not exist")
        if np.linalg.det(transform[:3, :3]) < 0:
            f = f[:, ::-1]  # a mirroring node keeps outward faces outward
        rgba = _geometry_rgba(geom)
        code = -1 if rgba is None else palette.setdefault(rgba, len(palette))
        parts_v.append(v)
        parts_f.append(f + offset)
        parts_c.append(np.full(len(f), code, dtype=np.int32))
        offset += len(v)
        count += len(f)
        if count > MAX_FACES:
            raise _BadMeshError(f"has more than the {MAX_FACES} faces limit")
    if not parts_f:
        return (
            np.zeros((0, 3)),
            np.zeros((0, 3), np.int32),
            np.zeros((0, 4)),
            np.zeros(0, np.int32),
        )
    colors = np.array(list(palette), dtype=np.float64).reshape(-1, 4)
    return (np.vstack(parts_v), np.vstack(parts_f), colors, np.concatenate(parts_c))


def _geometry_rgba(geom: trimesh.Trimesh) -> Rgba | None:
    """The one colour of a trimesh geometry's material (0..1), or None when it has none."""
    visual = getattr(geom, "visual", None)
    if visual is None:
        return None
    color = None
    if visual.kind == "texture":
        material = getattr(visual, "material", None)
        color = getattr(material, "baseColorFactor", None)
        if color is None:
            color = getattr(material, "diffuse", None)
    elif visual.kind in ("face", "vertex"):
        color = visual.main_color
    if color is None:
        return None
    raw = np.asarray(color)
    c = raw.astype(np.float64).ravel()
    if c.size not in (3, 4) or not np.all(np.isfinite(c)):
        return None
    if np.issubdtype(raw.dtype, np.integer) or c.max() > 1.0:
        c = c / 255.0  # trimesh keeps colours as 0..255
    if c.size == 3:
        c = np.append(c, 1.0)
    c = np.clip(c, 0.0, 1.0)
    return (round(c[0], 4), round(c[1], 4), round(c[2], 4), round(c[3], 4))


def _clean(vertices: np.ndarray, faces: np.ndarray, rgba: np.ndarray, index: np.ndarray) -> _Arrays:
    """Merge equal vertices; drop degenerate and repeated triangles and unused vertices."""
    vertices, merged = np.unique(vertices, axis=0, return_inverse=True)
    faces = merged.reshape(-1)[faces]
    tri = vertices[faces]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    scale = max(float(np.ptp(vertices, axis=0).max()), 1e-12)
    keep = area2 > (1e-12 * scale) ** 2
    keep &= (
        (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    )
    faces, index = faces[keep], index[keep]
    if len(faces):
        # a face and its rotations are one face; the reversed face (the back side) is kept
        roll = np.argmin(faces, axis=1)
        rows = np.arange(len(faces))[:, None]
        canonical = faces[rows, (roll[:, None] + np.arange(3)) % 3]
        _, first = np.unique(canonical, axis=0, return_index=True)
        first.sort()
        faces, index = faces[first], index[first]
    used, inverse = np.unique(faces.ravel(), return_inverse=True)
    faces = inverse.reshape(-1, 3).astype(np.int32)
    return vertices[used], faces, rgba, index.astype(np.int32)


def _finish(
    vertices: np.ndarray,
    faces: np.ndarray,
    rgba: np.ndarray,
    index: np.ndarray,
    factors: np.ndarray,
) -> MeshData:
    """The cached arrays with the SDF scale applied, as a ``MeshData``."""
    v = np.asarray(vertices, dtype=np.float64) * factors
    f = np.ascontiguousarray(faces, dtype=np.int32)
    if np.prod(np.sign(factors)) < 0:
        f = np.ascontiguousarray(f[:, ::-1])  # a mirroring scale keeps outward faces outward
    groups = []
    if len(rgba):
        palette = [tuple(float(x) for x in color) for color in rgba]
        for code, color in [(-1, UNCOLOURED), *enumerate(palette)]:
            members = np.flatnonzero(index == code).astype(np.int32)
            if len(members):
                groups.append((color, members))
    v.setflags(write=False)
    f.setflags(write=False)
    for _, members in groups:
        members.setflags(write=False)
    return MeshData(vertices=v, faces=f, colors=tuple(groups))
