"""What a loaded world holds, for a user who brings their own: ``worlds check``.

:func:`describe` summarises a :class:`~tb_explore.world.model.World` as plain data: its
models, its shapes by kind, its meshes (each read the way a run reads it, so a mesh that
would be skipped is named here), the model taken for the robot and the start pose, where its
obstacles lie in the floor band (the ground truth's extent), and every warning of the load.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from tb_explore.world.meshes import MeshError, load_mesh
from tb_explore.world.model import World
from tb_explore.world.truth import ground_truth


@dataclass(frozen=True)
class WorldReport:
    """A loaded world at a glance."""

    name: str
    source: str
    models: int  # models, the floor included
    obstacles: int  # models that are not only ground planes
    collision_shapes: dict[str, int]  # kind -> count
    visual_shapes: dict[str, int]  # kind -> count
    mesh_files: int  # distinct mesh files
    mesh_faces: int  # triangles of all distinct mesh files, as loaded
    robot: str | None  # the model taken for the robot and removed
    start: tuple[float, float, float] | None  # [m, m, rad] its pose
    # [m] xmin, xmax, ymin, ymax of what the robot can meet (the ground truth's band)
    extent: tuple[float, float, float, float] | None
    warnings: tuple[str, ...] = field(default=())  # the loader's and the meshes'


def describe(world: World) -> WorldReport:
    """The :class:`WorldReport` of ``world`` (reads each mesh file once, from the cache)."""
    collisions: Counter[str] = Counter()
    visuals: Counter[str] = Counter()
    faces: dict[tuple[str, tuple[float, ...]], int] = {}  # (file, scale) -> triangles
    warnings = list(world.warnings)
    for model in world.obstacles:
        for link in model.links:
            for counts, shapes in ((collisions, link.collisions), (visuals, link.visuals)):
                for geom in shapes:
                    counts[geom.kind] += 1
                    key = (str(geom.mesh_path), tuple(geom.size))
                    if geom.kind != "mesh" or key in faces:
                        continue
                    try:
                        faces[key] = len(load_mesh(key[0], geom.size).faces)  # type: ignore[arg-type]
                    except MeshError as exc:
                        warnings.append(str(exc))
                        faces[key] = 0
    truth = ground_truth(world, margin=0.0)
    extent = truth.extent if truth.obstacles else None
    start = None if world.start is None else (world.start.x, world.start.y, world.start.theta)
    return WorldReport(
        name=world.name,
        source=world.source,
        models=len(world.models),
        obstacles=len(world.obstacles),
        collision_shapes=dict(sorted(collisions.items())),
        visual_shapes=dict(sorted(visuals.items())),
        mesh_files=len({path for path, _ in faces}),
        mesh_faces=sum(faces.values()),
        robot=world.robot,
        start=start,
        extent=extent,
        warnings=tuple(dict.fromkeys(warnings)),
    )


def format_report(report: WorldReport) -> str:
    """The report as the lines ``worlds check`` prints."""

    def kinds(counts: dict[str, int]) -> str:
        return ", ".join(f"{n} {kind}" for kind, n in counts.items()) or "none"

    lines = [
        f"{report.name}: {report.source}",
        f"models: {report.models} ({report.obstacles} obstacles)",
        f"collision shapes: {kinds(report.collision_shapes)}",
        f"visual shapes: {kinds(report.visual_shapes)}",
        f"meshes: {report.mesh_files} files, {report.mesh_faces} triangles",
    ]
    if report.robot is not None:
        lines.append(f"robot model: {report.robot!r} (removed; the run starts at its pose)")
    if report.start is not None:
        x, y, yaw = report.start
        lines.append(f"start: {x:.3f} {y:.3f} {yaw:.3f}")
    else:
        lines.append("start: none saved (the origin unless --start is given)")
    if report.extent is not None:
        x0, x1, y0, y1 = report.extent
        lines.append(f"obstacles span: x {x0:.2f}..{x1:.2f} m, y {y0:.2f}..{y1:.2f} m")
    lines.append(f"warnings: {len(report.warnings)}")
    lines.extend(f"  {line}" for line in report.warnings)
    return "\n".join(lines)
