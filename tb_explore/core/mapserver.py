"""ROS map_server files: ``NAME.pgm`` + ``NAME.yaml``, written like map_saver, read like map_server.

Writing (map_saver, trinary): a cell value >= 65 becomes 0 (occupied, black), a value in
0..19 (below 19.6 = free_thresh 0.196 * 100) becomes 254 (free, white), anything else,
-1 included, 205 (unknown, grey). Rows go top to bottom, so the file's first row is the
map's highest y, and the yaml ``origin`` is the world pose of the lower-left pixel.

Reading (map_server, trinary): p = (255 - pixel) / 255 (``negate: 0``) or pixel / 255
(``negate: 1``), scaled for other maxvals; occupied (100) if p > occupied_thresh, free (0)
if p < free_thresh, else unknown (-1). With the thresholds above 0 -> 100, 254 -> 0 and
205 -> -1, so a written map reads back unchanged.
"""

from __future__ import annotations

import math
import re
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


class MapFileError(TbExploreError):
    """A map yaml or image that cannot be read."""


@dataclass(frozen=True, eq=False)
class LoadedMap:
    """A map read from disk: ``classes[row, col]`` with row 0 = lowest y."""

    classes: np.ndarray  # int8: -1 unknown, 0 free, 100 occupied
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


def read_map(yaml_path: Path | str) -> LoadedMap:
    """Load a map_server yaml and its image into (-1, 0, 100) classes."""
    yaml_path = Path(yaml_path)
    try:
        meta = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise MapFileError(f"map yaml '{yaml_path}' cannot be read: {exc.strerror}") from None
    except yaml.YAMLError:
        raise MapFileError(f"map yaml '{yaml_path}' is not valid YAML") from None
    if not isinstance(meta, dict):
        raise MapFileError(f"map yaml '{yaml_path}' is not a mapping")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapFileError(f"map yaml '{yaml_path}' has no '{key}'")
    image = Path(str(meta["image"]))
    if not image.is_absolute():
        image = yaml_path.parent / image
    resolution = float(meta["resolution"])
    origin = [float(v) for v in meta["origin"]]
    if len(origin) == 2:
        origin.append(0.0)
    if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
        raise MapFileError(f"map yaml '{yaml_path}': origin must be [x, y, yaw]")
    negate = int(meta.get("negate", 0))
    occ_th = float(meta.get("occupied_thresh", OCCUPIED_THRESH))
    free_th = float(meta.get("free_thresh", FREE_THRESH))
    pix, maxval = read_pgm(image)
    value = pix.astype(np.float64) / float(maxval)
    p = value if negate else 1.0 - value
    classes = np.full(pix.shape, -1, np.int8)
    classes[p > occ_th] = 100
    classes[p < free_th] = 0
    return LoadedMap(
        classes=np.ascontiguousarray(np.flipud(classes)),
        resolution=resolution,
        origin=(origin[0], origin[1], origin[2]),
    )
