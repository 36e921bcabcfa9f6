"""Worlds from floor plans: a map_server map (``map.yaml`` + its PGM or PNG) extruded into walls.

The map is read by ``core.mapserver`` (``negate``, the thresholds, ``mode`` and the origin's
yaw honoured). A cell whose map value is 100 (occupied; nav2's static costmap layer takes
exactly these as lethal) becomes wall. Every other cell is open floor, unknown ones included
(Gazebo would have nothing there), except that the edge of the mapped floor is sealed: an
unknown cell (or a cell beyond the image) with a 4-neighbour of open floor becomes wall too,
so the world is the floor the map knows, closed, and the robot cannot drive off it through
a gap of unknown cells in a wall. The wall cells are merged into few boxes: horizontal runs
of wall cells, runs over the same columns in consecutive rows stacked into one rectangle (or
the same on columns, whichever gives fewer), so the box count grows with the walls' outline,
not their area. Each 8-connected component of wall cells is one static model (an obstacle
for the scorer), the largest first; beyond MAX_MODELS (fewer for a big map: the scorer's
set-up grows with models x cells) the smallest components share the last model. A ground
plane is added. A map has no robot pose, so ``World.start`` is None: give the start pose
(``--start``) unless the world origin (0, 0) is open floor.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import Any, cast

import numpy as np

from tb_explore.config import WorldConfig
from tb_explore.core.frontier import label_components
from tb_explore.core.mapserver import MapFileError, read_map, read_pgm
from tb_explore.errors import WorldError
from tb_explore.world._sdf_parse import RawGeom, RawModel, builtin_model
from tb_explore.world.model import Geometry, GeometryKind, Link, Model, Transform, World
from tb_explore.world.sdf import DEFAULT_RGBA
from tb_explore.world.transforms import to_transform

logger = logging.getLogger(__name__)

DEFAULT_WALL_HEIGHT = WorldConfig().floorplan_wall_height  # [m] declared once, in config
MAX_PIXELS = 16_000_000  # map cells a floor plan may have (4000 x 4000: 200 m square at 5 cm)
MAX_IMAGE_BYTES = 256 * 2**20  # [bytes] larger image files are refused before reading
MAX_BOXES = 50_000  # wall boxes a floor plan may become (each is a simulator body)
MAX_MODELS = 100  # obstacle models at most; smaller components beyond share the last one
# models x cells of the walls' bounding box: the truth grid and the scorer's set-up grow
# with this product (about 1.5 s at this figure), so a big map gets fewer models
MODEL_CELL_BUDGET = 20_000_000
WALL_RGBA = DEFAULT_RGBA
OCCUPIED = 100  # map value of a wall cell


def _read_image(path: Path) -> tuple[np.ndarray, int]:
    """(pixels, maxval) of a PGM (the project's reader) or any image Pillow reads (PNG, BMP,
    ...): (H, W) grey or (H, W, C) with alpha last, rows top to bottom."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            magic = fh.read(2)
    except OSError as exc:
        raise MapFileError(f"map image '{path}' cannot be read: {exc.strerror}") from None
    if size > MAX_IMAGE_BYTES:
        raise MapFileError(
            f"map image '{path}' is {size / 2**20:.0f} MB, beyond the limit of "
            f"{MAX_IMAGE_BYTES // 2**20} MB"
        )
    if magic in (b"P5", b"P2"):
        pix, maxval = read_pgm(path)
        _check_pixels(path, pix.shape[1], pix.shape[0])
        return pix, maxval
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            _check_pixels(path, *img.size)
            return _pillow_pixels(img)
    except (UnidentifiedImageError, Image.DecompressionBombError):
        raise MapFileError(f"map image '{path}' is not an image Pillow can read") from None
    except (OSError, ValueError, SyntaxError) as exc:
        raise MapFileError(f"map image '{path}' cannot be decoded: {exc}") from None


def _check_pixels(path: Path, width: int, height: int) -> None:
    if width * height > MAX_PIXELS:
        raise MapFileError(
            f"map image '{path}' has {width} x {height} pixels, beyond the limit of "
            f"{MAX_PIXELS:,} (use a coarser map)"
        )


def _pillow_pixels(img: Any) -> tuple[np.ndarray, int]:  # img: a PIL.Image.Image
    """Pixels of a Pillow image in a layout ``core.mapserver.classify`` takes."""
    mode = img.mode
    if mode in ("I;16", "I;16B", "I;16L"):
        return np.asarray(img, dtype=np.uint16), 65535
    if mode in ("I", "F"):
        raise MapFileError(f"map image '{img.filename}': {mode!r} pixels are not a map image")
    if mode == "P":
        img = img.convert("RGBA" if "transparency" in img.info else "RGB")
    elif mode not in ("L", "LA", "RGB", "RGBA"):
        img = img.convert("RGBA" if "A" in mode else "L")
    return np.asarray(img, dtype=np.uint8), 255


def _runs(mask: np.ndarray) -> np.ndarray:
    """(N, 3) int64 rows (row, first col, end col) of the horizontal runs of ``mask``."""
    h, w = mask.shape
    padded = np.zeros((h, w + 2), np.int8)
    padded[:, 1:-1] = mask
    step = np.diff(padded, axis=1)
    sr, sc = np.nonzero(step == 1)  # row-major: the k-th start and k-th end share a run
    _, ec = np.nonzero(step == -1)
    return np.stack([sr, sc, ec], axis=1).astype(np.int64)


def _stack_runs(runs: np.ndarray) -> np.ndarray:
    """(M, 4) rectangles (row0, row1, col0, col1), ends exclusive: runs over the same columns
    in consecutive rows stacked into one rectangle."""
    if len(runs) == 0:
        return np.zeros((0, 4), np.int64)
    order = np.lexsort((runs[:, 0], runs[:, 2], runs[:, 1]))
    r = runs[order]
    new = np.ones(len(r), bool)
    new[1:] = (r[1:, 1] != r[:-1, 1]) | (r[1:, 2] != r[:-1, 2]) | (r[1:, 0] != r[:-1, 0] + 1)
    first = np.flatnonzero(new)
    last = np.append(first[1:], len(r)) - 1
    return np.stack([r[first, 0], r[last, 0] + 1, r[first, 1], r[first, 2]], axis=1)


def wall_rectangles(mask: np.ndarray) -> np.ndarray:
    """Disjoint rectangles (row0, row1, col0, col1) [cells, ends exclusive] whose union is
    exactly ``mask``: horizontal runs stacked over rows, or vertical runs stacked over
    columns, whichever gives fewer; rows sorted."""
    rows = _stack_runs(_runs(mask))
    cols = _stack_runs(_runs(mask.T))[:, [2, 3, 0, 1]]
    best = cols if len(cols) < len(rows) else rows
    return best[np.lexsort((best[:, 3], best[:, 2], best[:, 1], best[:, 0]))]


def _box(
    rect: np.ndarray, res: float, origin: tuple[float, float, float], height: float
) -> Geometry:
    """The wall box of a cell rectangle, in the world frame (the map's origin pose applied)."""
    r0, r1, c0, c1 = (int(v) for v in rect)
    ox, oy, yaw = origin
    u, v = 0.5 * (c0 + c1) * res, 0.5 * (r0 + r1) * res  # [m] centre in the map frame
    cos, sin = math.cos(yaw), math.sin(yaw)
    pose = Transform(
        (ox + cos * u - sin * v, oy + sin * u + cos * v, 0.5 * height),
        (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)),
    )
    return Geometry("box", pose, ((c1 - c0) * res, (r1 - r0) * res, height), rgba=WALL_RGBA)


def _ground() -> Model:
    """The stock ground plane (``world._sdf_parse.builtin_model``) as a placed model."""
    raw = builtin_model("ground_plane")
    assert isinstance(raw, RawModel)

    def place(g: RawGeom, frame: np.ndarray) -> Geometry:
        kind = cast(GeometryKind, g.kind)  # "plane"
        return Geometry(kind, to_transform(frame @ g.pose), g.size, rgba=g.rgba or DEFAULT_RGBA)

    links = []
    for link in raw.links:
        frame = raw.pose @ link.pose
        links.append(
            Link(
                link.name,
                to_transform(frame),
                tuple(place(g, frame) for g in link.collisions),
                tuple(place(g, frame) for g in link.visuals),
            )
        )
    return Model(raw.name, True, tuple(links))


def sealed_walls(values: np.ndarray) -> np.ndarray:
    """Wall cells of map ``values`` padded by one unknown cell all round: the occupied cells
    and the unknown cells with a 4-neighbour of open floor (free or 1..99). Bool (H+2, W+2)."""
    padded = np.pad(values, 1, constant_values=-1)
    unknown = padded < 0
    floor = (padded >= 0) & (padded < OCCUPIED)
    touch = np.zeros_like(unknown)
    touch[1:, :] |= floor[:-1, :]
    touch[:-1, :] |= floor[1:, :]
    touch[:, 1:] |= floor[:, :-1]
    touch[:, :-1] |= floor[:, 1:]
    return (padded == OCCUPIED) | (unknown & touch)


def _check_height(path: Path, wall_height: float) -> float:
    try:
        height = float(wall_height)
    except (TypeError, ValueError):
        height = math.nan
    if not (math.isfinite(height) and height > 0.0):
        raise WorldError(f"{path}: wall height must be a positive number [m], got {wall_height!r}")
    return height


def _extent_cells(walls: np.ndarray, res: float) -> int:
    """Cells of the wall cells' bounding box grown by the truth grid's 0.5 m margin all
    round (the truth grid's size at the map's resolution)."""
    rows, cols = np.flatnonzero(walls.any(axis=1)), np.flatnonzero(walls.any(axis=0))
    if not rows.size:
        return 1
    grow = 1 + 2 * math.ceil(0.5 / res)  # [cells]
    return int((rows[-1] - rows[0] + grow) * (cols[-1] - cols[0] + grow))


def _models(
    path: Path, walls: np.ndarray, res: float, origin: tuple[float, float, float], height: float
) -> list[Model]:
    """One static model per 8-connected wall component (largest first), at most
    MAX_MODELS and MODEL_CELL_BUDGET allow; the smallest components share the last one."""
    labels, n = label_components(walls, connectivity=8)
    rects = wall_rectangles(walls)
    if len(rects) > MAX_BOXES:
        raise WorldError(
            f"{path}: the map's walls make {len(rects):,} boxes, beyond the limit of "
            f"{MAX_BOXES:,} (a noisy or very large map: clean it or use a coarser one)"
        )
    sizes = np.bincount(labels[labels >= 0], minlength=n)
    rank = np.empty(n, np.int64)
    rank[np.lexsort((np.arange(n), -sizes))] = np.arange(n)  # 0 = largest; ties row-major
    budget = max(1, min(MAX_MODELS, MODEL_CELL_BUDGET // _extent_cells(walls, res)))
    # a rectangle lies in one component: its lower-left cell's
    group = np.minimum(rank[labels[rects[:, 0], rects[:, 2]]], budget - 1)
    models = []
    for g in range(min(n, budget)):
        mine = rects[group == g]
        boxes = [_box(rect, res, origin, height) for rect in mine]
        links = tuple(Link(f"box_{i}", box.pose, (box,), (box,)) for i, box in enumerate(boxes))
        name = f"walls_{g}" if g < budget - 1 or n <= budget else f"walls_{g}_and_smaller"
        models.append(Model(name, True, links))
    if n > budget:
        logger.info("%s: %d wall components in %d models", path, n, budget)
    return models


def load_floorplan(path: str | os.PathLike[str], wall_height: float = DEFAULT_WALL_HEIGHT) -> World:
    """Load a map_server map (yaml + PGM/PNG) as a World of static wall boxes
    ``wall_height`` [m] tall on a ground plane; ``World.start`` is None.

    Raises WorldError (one line, naming the file) for a missing or malformed yaml or image,
    an image beyond MAX_PIXELS, or walls beyond MAX_BOXES.
    """
    path = Path(path).expanduser()
    height = _check_height(path, wall_height)
    try:
        return _build(path, height)
    except WorldError:
        raise
    except MapFileError as exc:
        raise WorldError(str(exc)) from None
    except MemoryError:
        raise WorldError(f"{path}: map too large to load (MemoryError)") from None
    except Exception as exc:  # a bug must still not print a traceback at the user
        logger.debug("unexpected error loading %s", path, exc_info=True)
        msg = " ".join(f"{path}: cannot load floor plan: {type(exc).__name__}: {exc}".split())
        raise WorldError(msg) from None


def _build(path: Path, height: float) -> World:
    """The world of a map yaml (the work of :func:`load_floorplan`)."""
    loaded = read_map(path, read_image=_read_image)
    values = loaded.classes
    res = loaded.resolution
    ox, oy, yaw = loaded.origin
    walls = sealed_walls(values)  # one cell of padding all round: its origin is one cell out
    pad_origin = (
        ox - res * (math.cos(yaw) - math.sin(yaw)),
        oy - res * (math.sin(yaw) + math.cos(yaw)),
        yaw,
    )
    models = _models(path, walls, res, pad_origin, height)
    warnings = []
    occupied = int(np.count_nonzero(values == OCCUPIED))
    if not np.any((values >= 0) & (values < OCCUPIED)):
        warnings.append(f"{path}: the map has no free cells: there is no floor to explore")
        logger.warning("%s", warnings[-1])
    _log_origin(path, values, res, loaded.origin)
    logger.info(
        "%s: %d x %d cells, %d occupied + %d sealed unknown -> %d boxes in %d models",
        path,
        values.shape[1],
        values.shape[0],
        occupied,
        int(np.count_nonzero(walls)) - occupied,
        sum(len(m.links) for m in models),
        len(models),
    )
    return World(
        name=path.stem,
        source=str(path),
        models=(_ground(), *models),
        start=None,
        warnings=tuple(warnings),
    )


def _log_origin(
    path: Path, values: np.ndarray, res: float, origin: tuple[float, float, float]
) -> None:
    """Log what lies at the world origin, where a run without ``--start`` begins."""
    ox, oy, yaw = origin
    u = math.cos(yaw) * -ox + math.sin(yaw) * -oy  # [m] the origin in the map frame
    v = -math.sin(yaw) * -ox + math.cos(yaw) * -oy
    row, col = math.floor(v / res), math.floor(u / res)
    h, w = values.shape
    if not (0 <= row < h and 0 <= col < w):
        what = "outside the map"
    else:
        value = int(values[row, col])
        what = "wall" if value == OCCUPIED else "unknown" if value < 0 else "open floor"
    logger.info(
        "%s: the world origin (0, 0), where a run without a start begins, is %s", path, what
    )
