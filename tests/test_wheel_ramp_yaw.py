"""The wheel ramp keeps the base from rocking: braking out of an arc into a turn in place
at the yaw-rate cap, the true yaw rate stays under the contest's cap (+2 %)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import tb_explore
from tb_explore import Pose2D, Twist
from tb_explore.worldgen.sdf_writer import BoxSpec, world_xml


def empty_arena(folder: Path) -> Path:
    """A 6 x 6 m arena with walls only (none within reach of the circles driven)."""
    walls = [
        BoxSpec("n", 0.0, 3.05, 0.0, 6.2, 0.1, 0.5),
        BoxSpec("s", 0.0, -3.05, 0.0, 6.2, 0.1, 0.5),
        BoxSpec("e", 3.05, 0.0, 0.0, 0.1, 6.0, 0.5),
        BoxSpec("w", -3.05, 0.0, 0.0, 0.1, 6.0, 0.5),
    ]
    path = folder / "empty.sdf"
    path.write_text(world_xml("empty", walls, Pose2D(0.0, 0.0, 0.0)))
    return path


class BrakeIntoTurn:
    """Arcs at (0.178 m/s, 0.27 rad/s) for 4 s, then turns in place at the cap for 2 s;
    the turn's side flips every 12 s."""

    def __init__(self, ctx: object) -> None:
        self.ticks = 0
        self.state = "brake"

    def step(self, obs: object) -> Twist:
        """This tick's command."""
        self.ticks += 1
        side = 1.0 if (self.ticks // 120) % 2 == 0 else -1.0
        if self.ticks % 60 < 40:
            return Twist.from_vw(0.178, side * 0.27)
        return Twist.from_vw(0.0, side * 0.518)


@pytest.mark.slow
@pytest.mark.parametrize("ramp, holds", [(0.1, True), (0.0, False)])
def test_braking_into_a_turn_overshoots_only_without_the_wheel_ramp(
    ramp: float, holds: bool, tmp_path: Path
) -> None:
    """With the default 0.1 s ramp the largest true yaw rate away from contacts stays
    within pi/6 + 2 %; with the wheels stepped at once the base rocks and overshoots."""
    # linear_decel 1.5 m/s^2 brakes 0.178 m/s over two ticks (0.028 m/s, then 0), as the
    # follower's brake did where a run first overshot
    cfg = {"sim": {"wheel_ramp": ramp}, "limits": {"linear_decel": 1.5}}
    result = tb_explore.run(empty_arena(tmp_path), BrakeIntoTurn, time_limit=60, config=cfg)
    peak = result.summary["max_true_angular_speed_free"]
    assert result.summary["bumper_events"] == 0
    assert (peak <= math.pi / 6 * 1.02) is holds, peak
