"""Bumpers: driving into walls gives LEFT/CENTER/RIGHT by contact angle; behind gives nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import arena_world, box_model

from tb_explore.msgs import Bumper, BumperEvent, BumperState, Pose2D, Twist

WALL_FACE = 0.45  # [m] x of the test wall's face; the robot starts at the origin


def drive(sim, v: float, seconds: float, w: float = 0.0) -> list[BumperEvent]:
    """Command (v, w) at 10 Hz for ``seconds``; return the bumper events seen."""
    events: list[BumperEvent] = []
    for _ in range(int(round(seconds * 10))):
        sim.apply(Twist.from_vw(v, w))
        sim.advance(0.1)
        events.extend(sim.sense().bumper_events)
    return events


def wall_world():
    return arena_world(3.0, (box_model("wall", WALL_FACE + 0.05, 0.0, 0.1, 4.0, 1.0),))


@pytest.mark.parametrize(
    ("heading_deg", "expected"),
    [(0.0, Bumper.CENTER), (-50.0, Bumper.LEFT), (50.0, Bumper.RIGHT)],
)
def test_wall_contact_sector(make_sim, heading_deg: float, expected: Bumper) -> None:
    """Hitting the wall straight on is CENTER, 50 deg to the left LEFT, to the right RIGHT."""
    sim = make_sim(wall_world(), start=Pose2D(0.0, 0.0, math.radians(heading_deg)))
    events = drive(sim, 0.2, 2.5)
    pressed = [e for e in events if e.state == BumperState.PRESSED]
    assert pressed, "no bumper event"
    first = pressed[0]
    assert first.bumper == expected
    assert {e.bumper for e in pressed} == {expected}
    # the contact point lies on the base edge, at the wall's bearing in the base frame
    cx, cy = first.contact
    assert math.hypot(cx, cy) == pytest.approx(0.178, abs=0.01)
    assert math.degrees(math.atan2(cy, cx)) == pytest.approx(-heading_deg, abs=3.0)
    assert 0.0 < first.stamp < 2.5


def test_events_only_on_change_and_release(make_sim) -> None:
    """Pushing on keeps the bumper pressed without new events; backing off releases it."""
    sim = make_sim(wall_world())
    events = drive(sim, 0.2, 2.5)
    assert [(e.bumper, e.state) for e in events] == [(Bumper.CENTER, BumperState.PRESSED)]
    assert drive(sim, 0.2, 1.0) == []
    events = drive(sim, -0.2, 1.0)
    assert [(e.bumper, e.state) for e in events] == [(Bumper.CENTER, BumperState.RELEASED)]


def test_contact_behind_is_ignored(make_sim) -> None:
    """Reversing into the wall presses no bumper (Kobuki has none at the back)."""
    sim = make_sim(wall_world(), start=Pose2D(0.0, 0.0, math.pi))
    events = drive(sim, -0.2, 2.5)
    assert events == []
    assert sim.true_pose().x < WALL_FACE - 0.1  # it did reach the wall


def test_low_box_bumps_but_never_shows_in_the_scan(make_sim) -> None:
    """A 0.1 m tall box under the scan plane triggers CENTER but no scan beam sees it."""
    low = box_model("low", WALL_FACE + 0.2, 0.0, 0.4, 1.0, 0.1)
    sim = make_sim(arena_world(3.0, (low,)))
    events: list[BumperEvent] = []
    nearest = math.inf
    for _ in range(25):
        sim.apply(Twist.from_vw(0.2, 0.0))
        sim.advance(0.1)
        frame = sim.sense()
        events.extend(frame.bumper_events)
        if frame.scan is not None:
            nearest = min(nearest, float(np.nanmin(frame.scan.ranges)))
    assert [(e.bumper, e.state) for e in events][:1] == [(Bumper.CENTER, BumperState.PRESSED)]
    # the only things in view are the arena walls, > 2 m away
    assert nearest > 2.0


def _head_on_slip(make_sim, stop: bool) -> tuple[float, tuple[float, float]]:
    """A head-on hit at 0.25 m/s, then 0.3 s backing off at 0.08 m/s: the odometry's slip
    [m] over it and the wheel targets at the press."""
    from tb_explore.config import Config, with_overrides

    cfg = with_overrides(Config(), {"sim.bumper_stop": stop})
    sim = make_sim(wall_world(), start=Pose2D(-0.6, 0.0, 0.0), config=cfg)
    before = None
    for _ in range(60):
        sim.apply(Twist.from_vw(0.25, 0.0))
        sim.advance(0.1)
        frame = sim.sense()
        if any(e.state == BumperState.PRESSED for e in frame.bumper_events):
            break
        before = frame.odom.pose2d.x - (sim.true_pose().x + 0.6)  # [m] odometry error
    else:
        pytest.fail("no bumper press")
    targets = sim.wheel_targets
    sim.apply(Twist.from_vw(-0.08, 0.0))  # back off, as a controller would
    sim.advance(0.3)
    slip = sim.sense().odom.pose2d.x - (sim.true_pose().x + 0.6) - before  # [m]
    return slip, targets


def test_bumper_stop_ramps_the_wheels_down_from_the_press(make_sim) -> None:
    """With ``sim.bumper_stop`` a new press sets the wheels ramping to rest at the 50 Hz
    bumper sample (until the next command), so they push on the wall for less time: the
    odometry slips about 1.8 cm in a 0.25 m/s head-on hit, against 2.4 cm when the wheels
    keep their speed for the rest of the tick."""
    slip_stop, targets_stop = _head_on_slip(make_sim, True)
    slip_free, targets_free = _head_on_slip(make_sim, False)
    assert targets_stop == (0.0, 0.0) and targets_free != (0.0, 0.0)
    assert 0.0 < slip_stop < slip_free - 0.004


def test_touched_reports_any_contact_once_per_call(make_sim) -> None:
    """take_touched() is True after the base met the wall (in front or behind, bumper or
    not) and False once nothing touches it any more."""
    sim = make_sim(wall_world())
    assert not sim.take_touched()
    drive(sim, 0.2, 2.5)
    assert sim.take_touched()
    drive(sim, -0.2, 1.0)
    sim.take_touched()  # the release happened during this drive
    drive(sim, 0.0, 0.5)
    assert not sim.take_touched()
    behind = make_sim(wall_world(), start=Pose2D(0.0, 0.0, math.pi))
    drive(behind, -0.2, 2.5)  # backing into the wall: no bumper there, still a touch
    assert behind.take_touched()
