"""A sweep's targets: what one strategy must reach on every world, judged on its worst seed.

```yaml
targets:
  strategy: frontier            # the strategy judged (default frontier)
  min_coverage_300s: 0.95       # worst seed's coverage at 300 s
  min_coverage_end: 0.98        # worst seed's final coverage
  min_key_share: 0.90           # key obstacles found / total, over the seeds
  max_linear_speed: 0.255       # [m/s] true speed while the base touches nothing
  max_angular_speed: 0.534      # [rad/s] true yaw rate while the base touches nothing
  max_linear_speed_near: 0.102  # [m/s] true speed with the robot's edge near a tall obstacle
  max_false_free: 0.01          # share of truly occupied cells mapped free (strictly below)
  beats: random-walk            # mean coverage better than this strategy's (see below)
```

Every key is optional; a table column without a target shows its figure without a verdict.
``beats``: the mean coverage over seeds at 60 s, 180 s, 300 s and the end is higher than the
rival's by more than ``beats_tolerance`` (0.001) at one of them at least and lower by no more
than that at any (a run that ended sooner counts its final coverage).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

from tb_explore.sweep.figures import MARKS, RunFigures, mean
from tb_explore.trial.registry import is_registered_name, strategy_label


def names_strategy(target: str, spec: str, name: str) -> bool:
    """Whether the targets' ``strategy`` (or ``beats``) names the runs of ``spec`` (the
    sweep's strategy, e.g. ``frontier`` or ``/abs/my.py:Explorer``), whose class calls
    itself ``name``: the spec itself, its label (``Explorer``, ``my.py:frontier``) or the
    class's own name. A registered name (``frontier``) names only that built-in or plug-in,
    never user code whose class takes the name."""
    if target in (spec, strategy_label(spec)):
        return True
    return bool(name) and target == name and not is_registered_name(name)


BEATS_MARKS: tuple[float | None, ...] = (*MARKS, None)  # None: the end
BEATS_NAMES = ("60 s", "180 s", "300 s", "end")


@dataclass(frozen=True)
class Targets:
    """Targets of one strategy (None: not judged)."""

    strategy: str = "frontier"
    min_coverage_300s: float | None = None
    min_coverage_end: float | None = None
    min_key_share: float | None = None
    max_linear_speed: float | None = None  # [m/s]
    max_angular_speed: float | None = None  # [rad/s]
    max_linear_speed_near: float | None = None  # [m/s]
    max_false_free: float | None = None
    beats: str | None = None  # the rival strategy
    beats_tolerance: float = 0.001  # coverages within this count as equal


TARGET_KEYS = tuple(f.name for f in fields(Targets))


def parse_targets(value: Any, err: Callable[[str], Exception]) -> Targets | None:
    """The ``targets:`` mapping of a sweep file checked (``err`` builds the exception)."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise err("'targets' must be a mapping (" + ", ".join(TARGET_KEYS) + ")")
    out: dict[str, Any] = {}
    for key, item in value.items():
        if key not in TARGET_KEYS:
            raise err(f"unknown target '{key}' (" + ", ".join(TARGET_KEYS) + ")")
        if key in ("strategy", "beats"):
            if not isinstance(item, str) or not item:
                raise err(f"target '{key}' must be a strategy name, got {item!r}")
        elif (
            isinstance(item, bool)
            or not isinstance(item, (int, float))
            or not 0 <= item < float("inf")
        ):
            raise err(f"target '{key}' must be a number >= 0, got {item!r}")
        else:
            item = float(item)
        out[key] = item
    return Targets(**out)


@dataclass(frozen=True)
class Check:
    """One cell of the targets table: the figure shown and its verdict (None: no target)."""

    column: str
    text: str
    passed: bool | None = None

    def cell(self) -> str:
        """The figure followed by yes/no when judged."""
        if self.passed is None:
            return self.text
        return f"{self.text} {yes_no(self.passed)}"


def yes_no(ok: bool) -> str:
    """'yes' or 'no'."""
    return "yes" if ok else "no"


def _verdict(ok: bool | None) -> str:
    return "" if ok is None else f" {yes_no(ok)}"


def _at_most(value: float, limit: float | None) -> bool | None:
    return None if limit is None else value <= limit


def _at_least(value: float, limit: float | None) -> bool | None:
    return None if limit is None else value >= limit


def _peak(overall: float, free: float) -> str:
    """' (0.612)': the whole run's peak when collisions took it above the contact-free one."""
    return f" ({overall:.3f})" if overall > free + 5e-4 else ""


def beats(
    runs: Sequence[RunFigures], rival: Sequence[RunFigures], tolerance: float
) -> tuple[bool, list[tuple[str, float, float]]]:
    """Whether ``runs`` beat ``rival`` (see the module docstring) and the mean coverages
    compared: (mark name, ours, theirs)."""
    compared = []
    for name, mark in zip(BEATS_NAMES, BEATS_MARKS, strict=True):
        ours = mean([r.coverage_or_final(mark) for r in runs]) or 0.0
        theirs = mean([r.coverage_or_final(mark) for r in rival]) or 0.0
        compared.append((name, ours, theirs))
    not_worse = all(f >= r - tolerance for _, f, r in compared)
    better = any(f > r + tolerance for _, f, r in compared)
    return not_worse and better, compared


def judge_world(
    targets: Targets, runs: Sequence[RunFigures], rival: Sequence[RunFigures] = ()
) -> list[Check]:
    """The targets table's cells for one world: ``runs`` are the judged strategy's seeds,
    ``rival`` the seeds of ``targets.beats`` on the same world."""
    t = targets
    c300 = min(r.marks.get(300.0) or 0.0 for r in runs)
    final = min(r.final for r in runs)
    key = sum(r.key for r in runs)
    key_total = sum(r.key_total for r in runs)
    key_ok = None
    if t.min_key_share is not None:
        key_ok = key_total == 0 or key / key_total >= t.min_key_share
    explored = sum(r.explored for r in runs)
    v_free = max(r.max_v_free for r in runs)
    w_free = max(r.max_w_free for r in runs)
    v_all = max(r.max_v for r in runs)
    w_all = max(r.max_w for r in runs)
    near = [r.max_v_near for r in runs if r.max_v_near is not None]
    v_near = "; near –"
    if near:
        v_near = f"; near {max(near):.3f}" + _verdict(_at_most(max(near), t.max_linear_speed_near))
    v_text = f"{v_free:.3f}" + _verdict(_at_most(v_free, t.max_linear_speed))
    w_text = f"{w_free:.3f}" + _verdict(_at_most(w_free, t.max_angular_speed))
    ff = max(r.false_free for r in runs)
    checks = [
        Check("min cov 300 s", pct1(c300), _at_least(c300, t.min_coverage_300s)),
        Check("min final cov", pct1(final), _at_least(final, t.min_coverage_end)),
        Check("key found", f"{key}/{key_total}", key_ok),
        Check("explored runs", f"{explored}/{len(runs)}"),
        Check("max v", v_text + _peak(v_all, v_free) + v_near),
        Check("max w", w_text + _peak(w_all, w_free)),
        Check(
            "max false-free [%]",
            f"{100 * ff:.2f}",
            None if t.max_false_free is None else ff < t.max_false_free,
        ),
    ]
    if t.beats is not None:
        if rival:
            ok, compared = beats(runs, rival, t.beats_tolerance)
            detail = "; ".join(f"{n}: {100 * f:.1f} vs {100 * r:.1f}" for n, f, r in compared)
            checks.append(Check(f"beats {t.beats}", f"{yes_no(ok)} ({detail})"))
        else:
            checks.append(Check(f"beats {t.beats}", "–"))
    return checks


def pct1(value: float) -> str:
    """A share as a percentage with one decimal."""
    return f"{100 * value:.1f}"


def describe(targets: Targets) -> str:
    """One paragraph naming the targets, for the report."""
    t = targets
    parts = []
    if t.min_coverage_300s is not None:
        parts.append(f">= {t.min_coverage_300s:.0%} at 300 s")
    if t.min_coverage_end is not None:
        parts.append(f">= {t.min_coverage_end:.0%} at the end")
    if t.min_key_share is not None:
        parts.append(f">= {t.min_key_share:.0%} of key obstacles")
    speeds = []
    if t.max_linear_speed is not None:
        speeds.append(f"<= {t.max_linear_speed:g} m/s")
    if t.max_angular_speed is not None:
        speeds.append(f"<= {t.max_angular_speed:g} rad/s")
    if speeds:
        parts.append(
            "true speeds "
            + " and ".join(speeds)
            + " while the base touches nothing (the peak with collisions, when higher, in "
            "brackets: an impact pushes and twists the base past any commanded speed)"
        )
    if t.max_linear_speed_near is not None:
        parts.append(
            f"<= {t.max_linear_speed_near:g} m/s with the robot's edge within 0.25 m of a tall "
            "obstacle (`near`)"
        )
    if t.max_false_free is not None:
        parts.append(f"false-free < {t.max_false_free:.0%}")
    if t.beats is not None:
        parts.append(
            f"beats {t.beats} (mean coverage higher by more than {100 * t.beats_tolerance:g} "
            "point at 60 s, 180 s, 300 s or the end, and lower by no more than that at any of "
            "them: in an open arena both end near 100%, and getting there first is what counts)"
        )
    text = ", ".join(parts) if parts else "none set"
    return f"Targets for {t.strategy}: {text}. `yes`/`no` per target."
