"""Safe reading of SDF files and strict parsing of their text values (numbers, booleans, poses).

Every problem becomes a one-line :class:`~tb_explore.errors.WorldError` naming the file and
the element. XML is parsed with defusedxml: entity declarations and external references are
refused, so neither entity-expansion bombs nor external entities can get in.
"""

from __future__ import annotations

import logging
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import defusedxml
import defusedxml.ElementTree as SafeET
import numpy as np

from tb_explore.errors import WorldError
from tb_explore.world.transforms import pose_matrix, quat_matrix

logger = logging.getLogger("tb_explore.world.sdf")

MAX_FILE_BYTES = 50 * 1024 * 1024  # [bytes] larger SDF files are refused
MAX_SHAPES = 10_000  # collision + visual shapes per world, beyond that the file is refused
MAX_ENTITIES = 10_000  # models or links per world, beyond that the file is refused
MAX_NESTING = 16  # nested models / includes deeper than this are refused

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")
_TRUE = {"true", "1"}
_FALSE = {"false", "0"}


def one_line(text: str, limit: int = 300) -> str:
    """``text`` squeezed onto one line and cut to ``limit`` characters."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def quote(value: str, limit: int = 40) -> str:
    """A short, one-line, quoted rendering of a value taken from a file."""
    flat = one_line(value, limit)
    return repr(flat)


@dataclass
class Session:
    """State shared by every file of one load: warnings, counters, the model path."""

    model_path: tuple[Path, ...]
    warnings: list[str] = field(default_factory=list)
    shapes: int = 0
    entities: int = 0
    warned: set[str] = field(default_factory=set)

    def warn(self, message: str, key: str | None = None) -> None:
        """Log and record a one-line warning (once per ``key`` when given)."""
        if key is not None:
            if key in self.warned:
                return
            self.warned.add(key)
        line = one_line(message)
        logger.warning("%s", line)
        self.warnings.append(line)


@dataclass
class FileCtx:
    """One SDF file being read: its path (for relative URIs) and its label (for messages)."""

    path: Path
    session: Session
    include_stack: tuple[Path, ...] = ()

    @property
    def label(self) -> str:
        """The file name used in messages."""
        return str(self.path)

    @property
    def directory(self) -> Path:
        """Folder of the file (relative URIs resolve against it)."""
        return self.path.parent

    def error(self, where: str, problem: str) -> WorldError:
        """A one-line WorldError naming this file and the element ``where``."""
        text = f"{self.label}: {where}: {problem}" if where else f"{self.label}: {problem}"
        return WorldError(one_line(text, 400))

    def count_shape(self, where: str) -> None:
        """Count one shape; refuse absurd worlds."""
        self.session.shapes += 1
        if self.session.shapes > MAX_SHAPES:
            raise self.error(where, f"more than {MAX_SHAPES} shapes: refusing an absurd world")

    def count_entity(self, where: str) -> None:
        """Count one model or link; refuse absurd worlds."""
        self.session.entities += 1
        if self.session.entities > MAX_ENTITIES:
            raise self.error(
                where, f"more than {MAX_ENTITIES} models/links: refusing an absurd world"
            )


def read_xml(path: Path, what: str = "world file") -> ET.Element:
    """Root element of the XML file ``path``, read safely; WorldError on any problem."""
    label = str(path)
    try:
        if not path.exists():
            raise WorldError(f"{what} not found: {label}")
        if path.is_dir():
            raise WorldError(f"{label}: is a directory, not an SDF file")
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise WorldError(
                f"{label}: file is {size / 1e6:.0f} MB, larger than the "
                f"{MAX_FILE_BYTES // (1024 * 1024)} MB limit for SDF files"
            )
        with path.open("rb") as handle:
            data = handle.read(MAX_FILE_BYTES + 1)
    except WorldError:
        raise
    except (OSError, ValueError) as exc:
        raise WorldError(one_line(f"{label}: cannot read file: {exc}")) from None
    if len(data) > MAX_FILE_BYTES:
        raise WorldError(f"{label}: file larger than the SDF size limit")
    if not data.strip():
        raise WorldError(f"{label}: file is empty, not SDF")
    utf16 = data.startswith((b"\xff\xfe", b"\xfe\xff"))
    if b"\x00" in data and not utf16:
        raise WorldError(f"{label}: binary file, not SDF (XML) text")
    try:
        root = SafeET.fromstring(data, forbid_dtd=False, forbid_entities=True, forbid_external=True)
    except defusedxml.EntitiesForbidden as exc:
        raise WorldError(
            one_line(f"{label}: entity declaration {quote(str(exc.name))} is not allowed in SDF")
        ) from None
    except (defusedxml.ExternalReferenceForbidden, defusedxml.DTDForbidden) as exc:
        raise WorldError(
            one_line(f"{label}: external reference / DTD is not allowed in SDF ({exc})")
        ) from None
    except defusedxml.DefusedXmlException as exc:
        raise WorldError(one_line(f"{label}: unsafe XML refused: {exc}")) from None
    except ET.ParseError as exc:
        raise WorldError(one_line(f"{label}: not valid XML: {exc}")) from None
    except (ValueError, LookupError, UnicodeError, RecursionError, MemoryError) as exc:
        raise WorldError(one_line(f"{label}: not valid XML: {type(exc).__name__}")) from None
    if not isinstance(root.tag, str):
        raise WorldError(f"{label}: not an SDF file (no root element)")
    return root


def text_of(elem: ET.Element) -> str:
    """All the text of an element (comments dropped), stripped."""
    return "".join(elem.itertext()).strip()


def parse_numbers(
    ctx: FileCtx,
    elem: ET.Element,
    where: str,
    counts: tuple[int, ...],
    allow_nonfinite: bool = False,
) -> list[float]:
    """The whitespace-separated numbers of ``elem``; their count must be one of ``counts``.

    Numbers must be plain decimals (``1``, ``-2.5``, ``3e-06``); ``nan``/``inf`` and values
    that overflow are refused unless ``allow_nonfinite`` (used for saved ``<state>`` poses,
    where a non-finite value means the model flew away).
    """
    tokens = text_of(elem).split()
    if len(tokens) not in counts:
        want = " or ".join(str(c) for c in counts)
        shown = quote(" ".join(tokens)) if tokens else "nothing"
        raise ctx.error(where, f"expected {want} numbers, got {len(tokens)} ({shown})")
    values: list[float] = []
    for tok in tokens:
        special = tok.lower().lstrip("+-") in ("nan", "inf", "infinity")
        if _NUMBER.match(tok) or (allow_nonfinite and special):
            val = float(tok)
        else:
            raise ctx.error(where, f"not a number: {quote(tok)}")
        if not math.isfinite(val) and not allow_nonfinite:
            raise ctx.error(where, f"number out of range: {quote(tok)}")
        values.append(val)
    return values


def parse_positive(ctx: FileCtx, elem: ET.Element | None, where: str, count: int) -> list[float]:
    """``count`` strictly positive numbers from a required element."""
    if elem is None:
        raise ctx.error(where, "missing (required)")
    values = parse_numbers(ctx, elem, where, (count,))
    for val in values:
        if val <= 0.0:
            raise ctx.error(where, f"must be positive, got {val:g}")
    return values


def parse_bool(ctx: FileCtx, elem: ET.Element | None, where: str, default: bool) -> bool:
    """An SDF boolean: true/1 or false/0 (case and whitespace tolerant)."""
    if elem is None:
        return default
    raw = text_of(elem).lower()
    if raw in _TRUE:
        return True
    if raw in _FALSE:
        return False
    if not raw:
        return default
    raise ctx.error(where, f"not a boolean (true/false/1/0): {quote(raw)}")


def parse_pose(
    ctx: FileCtx, elem: ET.Element | None, where: str, allow_nonfinite: bool = False
) -> np.ndarray:
    """4x4 transform of a ``<pose>`` (identity if absent or empty).

    Accepts ``x y z roll pitch yaw`` (radians; degrees with ``degrees='true'``) and, as in
    SDF 1.9, ``x y z qx qy qz qw`` with ``rotation_format='quat_xyzw'``.
    """
    if elem is None or not text_of(elem):
        return np.eye(4)
    quat = (elem.get("rotation_format") or "").strip().lower() == "quat_xyzw"
    vals = parse_numbers(ctx, elem, where, (7,) if quat else (6,), allow_nonfinite)
    if not all(math.isfinite(v) for v in vals):
        return np.full((4, 4), np.nan)  # only reachable with allow_nonfinite
    if quat:
        try:
            rot = quat_matrix(*vals[3:7])
        except ValueError:
            if allow_nonfinite:
                return np.full((4, 4), np.nan)
            raise ctx.error(where, "zero or non-finite quaternion") from None
        out = np.eye(4)
        out[:3, :3] = rot
        out[:3, 3] = vals[:3]
        return out
    if (elem.get("degrees") or "").strip().lower() in _TRUE:
        vals[3:] = [math.radians(v) for v in vals[3:]]
    return pose_matrix(*vals)
