"""ROS map_server files: ``NAME.pgm`` + ``NAME.yaml``, written like map_saver, read like map_server.

Writing (map_saver, trinary): a cell value >= 65 becomes 0 (occupied, black), a value in
0..19 (below 19.6 = free_thresh 0.196 * 100) becomes 254 (free, white), anything else,
-1 included, 205 (unknown, grey). Rows go top to bottom, so the file's first row is the
map's highest y, and the yaml ``origin`` is the world pose of the lower-left pixel.

Reading (map_server): the shade s of a pixel is the mean of its colour channels over maxval
(0 black .. 1 white), and p = 1 - s (``negate: 0``) or s (``negate: 1``). ``mode: trinary``
(the default; an alpha channel is averaged in with the colours): occupied (100) if
p > occupied_thresh, free (0) if p < free_thresh, else unknown (-1). With the thresholds
above 0 -> 100, 254 -> 0 and 205 -> -1, so a written map reads back unchanged.
``mode: scale``: a pixel that is not opaque is unknown; between the thresholds p maps
linearly onto 0..100. ``mode: raw``: the value is round(255 s) when that is 0..100, else
unknown (nav2's rule, which ignores ``negate``). The image is a PGM here; callers that read
other formats pass their own ``read_image``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from tb_explore.errors import TbExploreError
from tb_explore.msgs import OccupancyGrid

OCCUPIED_PIXEL = 0
FREE_PIXEL = 254
UNKNOWN_PIXEL = 205
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196
MAP_MODES = ("trinary", "scale", "raw")


class MapFileError(TbExploreError):
    """A map yaml or image that cannot be read."""


@dataclass(frozen=True, eq=False)
class LoadedMap:
    """A map read from disk: ``classes[row, col]`` with row 0 = lowest y."""

    classes: np.ndarray  # int8: -1 unknown, 0 free, 100 occupied (1..99: scale, raw modes)
    resolution: float  # [m/cell]
    origin: tuple[float, float, float]  # (x [m], y [m], yaw [rad]) of the lower-left pixel


def grid_to_pixels(
    data: np.ndarray,
    occupied_thresh: float = OCCUPIED_THRESH,
    free_thresh: float = FREE_THRESH,
) -> np.ndarray:
    """OccupancyGrid values [row=iy from bottom] -> uint8 image rows top to bottom."""
    data = np.asarray(data)
    pix = np.full(data.shape, UNKNOWN_PIXEL, np.uint8)
    pix[(data >= 0) & (data < free_thresh * 100.0)] = FREE_PIXEL
    pix[data >= occupied_thresh * 100.0] = OCCUPIED_PIXEL
    return np.ascontiguousarray(np.flipud(pix))


def write_map(stem: Path | str, grid: OccupancyGrid) -> tuple[Path, Path]:
    """Write ``stem.pgm`` (P5) and ``stem.yaml``; returns (pgm_path, yaml_path)."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    pgm_path = stem.parent / f"{stem.name}.pgm"
    yaml_path = stem.parent / f"{stem.name}.yaml"
    pix = grid_to_pixels(grid.data)
    height, width = pix.shape
    res = float(grid.info.resolution)
    header = (
        f"P5\n# CREATOR: tb_explore map_saver {res:.3f} m/pix\n{width} {height}\n255\n"
    ).encode("ascii")
    pgm_path.write_bytes(header + pix.tobytes())
    o = grid.info.origin
    text = (
        f"image: {pgm_path.name}\n"
        f"resolution: {res!r}\n"
        f"origin: [{float(o.x)!r}, {float(o.y)!r}, {float(o.theta)!r}]\n"
        "negate: 0\n"
        f"occupied_thresh: {OCCUPIED_THRESH}\n"
        f"free_thresh: {FREE_THRESH}\n"
    )
    yaml_path.write_text(text, encoding="utf-8")
    return pgm_path, yaml_path


def _pgm_tokens(data: bytes, count: int) -> tuple[list[bytes], int]:
    """The first ``count`` header tokens (comments skipped) and the offset after them."""
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < count:
        # skip whitespace and comments
        while pos < len(data):
            ch = data[pos : pos + 1]
            if ch.isspace():
                pos += 1
            elif ch == b"#":
                nl = data.find(b"\n", pos)
                pos = len(data) if nl < 0 else nl + 1
            else:
                break
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace() and data[pos : pos + 1] != b"#":
            pos += 1
        if start == pos:
            raise MapFileError("truncated PGM header")
        tokens.append(data[start:pos])
    return tokens, pos


def read_pgm(path: Path | str) -> tuple[np.ndarray, int]:
    """Read a P5 (binary) or P2 (ASCII) PGM; returns (pixels [rows top to bottom], maxval)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MapFileError(f"map image '{path}' cannot be read: {exc.strerror}") from None
    tokens, pos = _pgm_tokens(data, 4)
    magic = tokens[0]
    try:
        width, height, maxval = (int(t) for t in tokens[1:4])
    except ValueError:
        raise MapFileError(f"map image '{path}': bad PGM header") from None
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapFileError(f"map image '{path}': bad PGM size or maxval")
    n = width * height
    if magic == b"P5":
        pos += 1  # exactly one whitespace byte after maxval
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        raw = data[pos : pos + n * dtype.itemsize]
        if len(raw) < n * dtype.itemsize:
            raise MapFileError(f"map image '{path}': truncated pixel data")
        pix = np.frombuffer(raw, dtype=dtype).astype(np.int64)
    elif magic == b"P2":
        body = re.sub(rb"#[^\n]*", b"", data[pos:]).split()
        if len(body) < n:
            raise MapFileError(f"map image '{path}': truncated pixel data")
        pix = np.array([int(t) for t in body[:n]], dtype=np.int64)
    else:
        raise MapFileError(f"map image '{path}': not a PGM (P5 or P2) file")
    return pix.reshape(height, width), maxval


@dataclass(frozen=True)
class MapMeta:
    """The checked fields of a map_server yaml."""

    yaml_path: Path
    image: Path  # the image file, resolved against the yaml's folder
    resolution: float  # [m/cell]
    origin: tuple[float, float, float]  # (x [m], y [m], yaw [rad]) of the lower-left pixel
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str  # one of MAP_MODES


def _number(meta: dict, key: str, default: float | None, where: str) -> float:
    value = meta.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MapFileError(f"map yaml '{where}': {key} must be a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise MapFileError(f"map yaml '{where}': {key} must be finite, got {value!r}")
    return float(value)


def read_map_meta(yaml_path: Path | str) -> MapMeta:
    """Read and check a map_server yaml (one-line MapFileError naming the file)."""
    yaml_path = Path(yaml_path)
    try:
        meta = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise MapFileError(f"map yaml '{yaml_path}' cannot be read: {exc.strerror}") from None
    except (yaml.YAMLError, UnicodeDecodeError):
        raise MapFileError(f"map yaml '{yaml_path}' is not valid YAML") from None
    if not isinstance(meta, dict):
        raise MapFileError(f"map yaml '{yaml_path}' is not a mapping")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapFileError(f"map yaml '{yaml_path}' has no '{key}'")
    if not isinstance(meta["image"], str) or not meta["image"].strip():
        raise MapFileError(f"map yaml '{yaml_path}': image must be a file name")
    image = Path(meta["image"].strip()).expanduser()
    if not image.is_absolute():
        image = yaml_path.parent / image
    resolution = _number(meta, "resolution", None, str(yaml_path))
    if resolution <= 0.0:
        raise MapFileError(f"map yaml '{yaml_path}': resolution must be positive [m/pixel]")
    raw_origin = meta["origin"]
    ok = isinstance(raw_origin, list | tuple) and len(raw_origin) in (2, 3)
    origin = (
        [float(v) for v in raw_origin]
        if ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in raw_origin)
        else []
    )
    if len(origin) == 2:
        origin.append(0.0)
    if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
        raise MapFileError(f"map yaml '{yaml_path}': origin must be [x, y, yaw]")
    negate = meta.get("negate", 0)
    if negate not in (0, 1):  # True and False compare equal to 1 and 0
        raise MapFileError(f"map yaml '{yaml_path}': negate must be 0 or 1, got {negate!r}")
    occ_th = _number(meta, "occupied_thresh", OCCUPIED_THRESH, str(yaml_path))
    free_th = _number(meta, "free_thresh", FREE_THRESH, str(yaml_path))
    if not 0.0 <= free_th < occ_th <= 1.0:
        raise MapFileError(
            f"map yaml '{yaml_path}': thresholds must satisfy 0 <= free_thresh < "
            f"occupied_thresh <= 1, got {free_th:g} and {occ_th:g}"
        )
    mode = str(meta.get("mode", "trinary")).strip().lower()
    if mode not in MAP_MODES:
        raise MapFileError(
            f"map yaml '{yaml_path}': mode must be one of {', '.join(MAP_MODES)}, got {mode!r}"
        )
    return MapMeta(
        yaml_path=yaml_path,
        image=image,
        resolution=resolution,
        origin=(origin[0], origin[1], origin[2]),
        negate=bool(negate),
        occupied_thresh=occ_th,
        free_thresh=free_th,
        mode=mode,
    )


def classify(pixels: np.ndarray, maxval: int, meta: MapMeta) -> np.ndarray:
    """Map values (int8, rows bottom to top) of an image's pixels, the way map_server loads.

    ``pixels``: (H, W) grey or (H, W, C) with C = 2 (grey, alpha), 3 (RGB) or 4 (RGBA), rows
    top to bottom, values 0..``maxval``.
    """
    pix = np.asarray(pixels, dtype=np.float64)
    if pix.ndim == 2:
        pix = pix[:, :, None]
    if pix.ndim != 3 or pix.shape[2] not in (1, 2, 3, 4):
        raise ValueError(f"pixels must be (H, W) or (H, W, 1..4), got shape {pixels.shape}")
    has_alpha = pix.shape[2] in (2, 4)
    colour = pix[:, :, :-1] if has_alpha else pix
    alpha = pix[:, :, -1] if has_alpha else None
    scale = float(maxval)
    # trinary averages the alpha channel in with the colours, the other modes do not
    shade = (pix if meta.mode == "trinary" else colour).mean(axis=2) / scale
    out = np.full(shade.shape, -1, np.int8)
    if meta.mode == "raw":
        value = np.round(shade * 255.0)
        ok = (value >= 0.0) & (value <= 100.0)
        out[ok] = value[ok].astype(np.int8)
        return np.ascontiguousarray(np.flipud(out))
    p = shade if meta.negate else 1.0 - shade
    occ_th, free_th = meta.occupied_thresh, meta.free_thresh
    if meta.mode == "scale":
        between = (p >= free_th) & (p <= occ_th)
        ramp = np.rint((p - free_th) / (occ_th - free_th) * 100.0)
        out[between] = ramp[between].astype(np.int8)
    out[p > occ_th] = 100
    out[p < free_th] = 0
    if meta.mode == "scale" and alpha is not None:
        out[alpha < scale] = -1
    return np.ascontiguousarray(np.flipud(out))


def read_map(
    yaml_path: Path | str,
    read_image: Callable[[Path], tuple[np.ndarray, int]] = read_pgm,
) -> LoadedMap:
    """Load a map_server yaml and its image into map values: -1 unknown, 0 free, 100
    occupied (``scale`` and ``raw`` modes also give 1..99).

    ``read_image(path) -> (pixels, maxval)`` reads the image (default: PGM only); see
    :func:`classify` for the pixel layouts it may return.
    """
    meta = read_map_meta(yaml_path)
    pix, maxval = read_image(meta.image)
    return LoadedMap(
        classes=classify(pix, maxval, meta),
        resolution=meta.resolution,
        origin=meta.origin,
    )
