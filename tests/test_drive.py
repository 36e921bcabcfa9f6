"""The wheel drive through its public methods, with the motor and step calls recorded."""

from __future__ import annotations

import pytest

import tb_explore.sim.drive as drive_module
from tb_explore.sim.drive import WheelDrive

RADIUS = 0.035  # [m]
SEPARATION = 0.23  # [m]


@pytest.fixture
def calls(monkeypatch):
    """Every motor call's targets, and "t" / "s" for each motor call and physics step."""
    log: dict[str, list] = {"targets": [], "events": []}
    pb = drive_module.pybullet

    def control(*args: object, **kw: object) -> None:
        log["targets"].append(tuple(kw["targetVelocities"]))  # type: ignore[arg-type]
        log["events"].append("t")

    monkeypatch.setattr(pb, "setJointMotorControlArray", control)
    monkeypatch.setattr(pb, "stepSimulation", lambda *a, **k: log["events"].append("s"))
    return log


def _drive(ramp_steps: int) -> WheelDrive:
    return WheelDrive(0, 1, [2, 3], RADIUS, SEPARATION, 5.0, ramp_steps)


def test_a_twist_becomes_wheel_speeds(calls) -> None:
    """(v, w) -> (left, right) = ((v - w b / 2) / r, (v + w b / 2) / r); without a ramp
    the motors get it at once, and the same twist again sends nothing."""
    d = _drive(1)
    d.command(0.2, 0.5)
    half = 0.5 * SEPARATION / 2.0
    expected = ((0.2 - half) / RADIUS, (0.2 + half) / RADIUS)
    assert calls["targets"] == [expected]
    assert d.target == d.sent == expected and not d.ramping
    d.command(0.2, 0.5)
    assert len(calls["targets"]) == 1


def test_a_ramp_sends_one_increment_before_each_step(calls) -> None:
    """Over four steps: a quarter, a half, three quarters, then the target exactly; the
    steps asked for beyond the ramp are handed back."""
    d = _drive(4)
    d.command(0.1, 0.0)
    assert d.ramping and calls["targets"] == []
    b = 0.1 / RADIUS
    assert d.run_ramp(6) == 2
    assert calls["targets"] == [(b * k / 4, b * k / 4) for k in (1, 2, 3)] + [(b, b)]
    assert "".join(calls["events"]) == "ts" * 4
    assert not d.ramping and d.sent == (b, b)


def test_send_sets_targets_at_once_and_a_new_ramp_starts_from_what_was_sent(calls) -> None:
    """``send`` sets targets at once and ends a ramp in progress; a command mid-ramp (a
    stop included) ramps from the last targets sent, never from the old goal."""
    d = _drive(4)
    d.command(0.1, 0.0)
    d.run_ramp(2)
    d.send((0.0, 0.0))
    assert calls["targets"][-1] == (0.0, 0.0) and not d.ramping
    assert d.target == d.sent == (0.0, 0.0)
    d.command(0.1, 0.0)
    d.run_ramp(2)
    half_way = d.sent
    d.command(0.0, 0.0)  # a stop ramps down from half way
    assert d.ramping
    d.run_ramp(1)
    assert calls["targets"][-1] == pytest.approx((0.75 * half_way[0], 0.75 * half_way[1]))
    assert d.run_ramp(5) == 2 and d.sent == (0.0, 0.0)
