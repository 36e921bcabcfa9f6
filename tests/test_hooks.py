"""Run observers: what they are told, and that a failing one never ends the run."""

from __future__ import annotations

import tb_explore
from tb_explore.trial.hooks import RunStart, TickInfo


class Recorder:
    """Keeps everything it is told."""

    def __init__(self) -> None:
        self.start: RunStart | None = None
        self.ticks: list[TickInfo] = []
        self.ended = None

    def on_start(self, run: RunStart) -> None:
        self.start = run

    def on_tick(self, tick: TickInfo) -> None:
        self.ticks.append(tick)

    def on_end(self, record) -> None:
        self.ended = record


class Broken:
    """Raises on its third tick."""

    def __init__(self) -> None:
        self.calls = 0

    def on_tick(self, tick: TickInfo) -> None:
        self.calls += 1
        if self.calls == 3:
            raise RuntimeError("observer bug")


def test_observers_see_every_tick_and_a_broken_one_is_dropped(caplog):
    """Every tick reaches the observers with the applied command; an observer that raises
    is logged and dropped, and the run and the others go on."""
    rec, broken = Recorder(), Broken()
    res = tb_explore.run("practice", "random-walk", time_limit=2, observers=[broken, rec])
    assert res.summary["stop_reason"] == "time_limit"
    assert broken.calls == 3
    assert "observer Broken failed in on_tick and was dropped" in caplog.text
    assert rec.start is not None and rec.start.world == "practice"
    assert len(rec.ticks) == len(res.trajectory) == 21
    assert [t.stamp for t in rec.ticks] == list(res.trajectory["t"])
    assert [t.cmd.v for t in rec.ticks] == list(res.trajectory["cmd_v"])
    assert rec.ticks[0].scan is not None and rec.ticks[-1].cmd.v == 0.0
    assert rec.ended is res.record
