"""What meshes cost: a world against the same world with every box and cylinder a mesh.

``python -m tb_explore.bench.meshes [--world practice] [--time 120] [--repeat 2]``
(``tools/bench_meshes``) writes a copy of the world's SDF in which every ``<box>`` and
``<cylinder>`` is a ``<mesh>`` of a unit shape (OBJ for boxes, binary STL for cylinders of 32
sides) with the shape's size as its ``<scale>``, then measures, each in a fresh process:

- the start-up: the wall time of a 1 s run, box world; mesh world with a cold mesh cache (a
  new, empty ``TB_EXPLORE_CACHE``); mesh world with the cache warm;
- the cost per simulated second of a ``--time`` run of each world (the run's own wall time
  over its simulated time), the best of ``--repeat`` runs.

The mesh world's ratios are the figures of issue 28: a second (cached) start at most 1 s
slower than the box world, and at most 1.3x its cost per simulated second.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from tb_explore.world.sdf import locate_world, read_xml

CYLINDER_SIDES = 32


def _unit_box_obj(path: Path) -> None:
    """A 1 x 1 x 1 m box centred on the origin, as OBJ text."""
    corners = [(x, y, z) for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
    quads = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = [f"v {x} {y} {z}" for x, y, z in corners]
    for a, b, c, d in quads:
        lines += [f"f {a} {b} {c}", f"f {a} {c} {d}"]
    path.write_text("\n".join(lines) + "\n")


def _unit_cylinder_stl(path: Path) -> None:
    """A cylinder of radius 1 m and length 1 m along z, centred, as binary STL."""
    ang = np.linspace(0.0, 2.0 * math.pi, CYLINDER_SIDES, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    tris: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    top, bottom = np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, -0.5])
    for i in range(CYLINDER_SIDES):
        a, b = ring[i], ring[(i + 1) % CYLINDER_SIDES]
        a_lo, b_lo = np.array([*a, -0.5]), np.array([*b, -0.5])
        a_hi, b_hi = np.array([*a, 0.5]), np.array([*b, 0.5])
        tris += [(a_lo, b_lo, b_hi), (a_lo, b_hi, a_hi), (top, a_hi, b_hi), (bottom, b_lo, a_lo)]
    data = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    for k, (p, q, r) in enumerate(tris):
        normal = np.cross(q - p, r - p)
        data["n"][k] = normal / (np.linalg.norm(normal) or 1.0)
        data["v"][k] = (p, q, r)
    header = b"tb_explore bench unit cylinder".ljust(80, b" ")
    path.write_bytes(header + np.uint32(len(tris)).tobytes() + data.tobytes())


def mesh_copy(world: str, folder: Path) -> Path:
    """Write ``folder/NAME_meshes.sdf``: ``world`` with every box and cylinder a mesh."""
    src = locate_world(world)
    folder.mkdir(parents=True, exist_ok=True)
    _unit_box_obj(folder / "unit_box.obj")
    _unit_cylinder_stl(folder / "unit_cylinder.stl")
    root = read_xml(src)
    for geometry in root.iter("geometry"):
        for shape in list(geometry):
            if shape.tag == "box":
                size = (shape.findtext("size") or "1 1 1").split()
                scale = " ".join(size)
                uri = "unit_box.obj"
            elif shape.tag == "cylinder":
                r = float(shape.findtext("radius") or 1.0)
                length = float(shape.findtext("length") or 1.0)
                scale = f"{r} {r} {length}"
                uri = "unit_cylinder.stl"
            else:
                continue
            geometry.remove(shape)
            mesh = ET.SubElement(geometry, "mesh")
            ET.SubElement(mesh, "uri").text = uri
            ET.SubElement(mesh, "scale").text = scale
    out = folder / f"{src.stem}_meshes.sdf"
    ET.ElementTree(root).write(out)
    return out


def _run(world: str, seconds: float, env: dict[str, str], out: Path) -> tuple[float, dict]:
    """(wall time of the whole command [s], its summary) of one run in a fresh process."""
    cmd = [sys.executable, "-m", "tb_explore", "--world", world, "--time-limit", str(seconds)]
    cmd += ["--quiet", "--out", str(out)]
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    return wall, json.loads((out / "summary.json").read_text())


def run_bench(world: str, seconds: float, repeat: int) -> dict[str, float]:
    """The figures above, in a dict (times [s], costs [ms per simulated s])."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        meshes = str(mesh_copy(world, root / "world"))
        env = dict(os.environ)
        cold_env = {**env, "TB_EXPLORE_CACHE": str(root / "cold_cache")}
        warm_env = {**env, "TB_EXPLORE_CACHE": str(root / "warm_cache")}
        _run(meshes, 1.0, warm_env, root / "fill")  # fills the warm cache
        figures: dict[str, float] = {}
        figures["start_boxes_s"] = min(_run(world, 1.0, env, root / f"sb{i}")[0] for i in range(3))
        figures["start_meshes_cold_s"] = _run(meshes, 1.0, cold_env, root / "sc")[0]
        figures["start_meshes_warm_s"] = min(
            _run(meshes, 1.0, warm_env, root / f"sw{i}")[0] for i in range(3)
        )
        for label, name, run_env in (("boxes", world, env), ("meshes", meshes, warm_env)):
            costs = []
            for i in range(repeat):
                _, summary = _run(name, seconds, run_env, root / f"{label}{i}")
                costs.append(1000.0 * summary["wall_time_s"] / max(summary["sim_time_s"], 1e-9))
            figures[f"cost_{label}_ms_per_s"] = min(costs)
            figures[f"coverage_{label}"] = summary["coverage"]
        figures["start_warm_extra_s"] = figures["start_meshes_warm_s"] - figures["start_boxes_s"]
        figures["cost_ratio"] = figures["cost_meshes_ms_per_s"] / figures["cost_boxes_ms_per_s"]
        return figures


def main(argv: list[str] | None = None) -> int:
    """Command line: print the figures as a table (or JSON)."""
    parser = argparse.ArgumentParser(prog="bench_meshes", description=__doc__.split("\n")[0])
    parser.add_argument("--world", default="practice", help="an SDF world (default practice)")
    parser.add_argument("--time", type=float, default=120.0, help="[s] simulated per run")
    parser.add_argument("--repeat", type=int, default=2, help="runs per world (best counts)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)
    figures = run_bench(args.world, args.time, max(1, args.repeat))
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    for key, value in figures.items():
        print(f"{key:<26} {value:10.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
