"""A user's strategy in its own process (``--isolate``): observations in, commands out.

The run talks to an isolated strategy the way a ROS node talks to the robot: each control
tick it sends the :class:`~tb_explore.control.base.Observation` and receives the command
and the strategy's report (state, done, its ending, plan and goal). Nothing else crosses:
the strategy's process is a fresh interpreter (``python -m tb_explore.trial._isolated_child``,
never a fork of the run, which would carry the simulator and the ground truth in memory),
started in its own session and an empty temporary working directory, and given only the
strategy's code, its parameters, the config, the seed and the camera offset (what
:class:`~tb_explore.strategy.StrategyContext` carries).

:class:`IsolatedStrategy` is the stand-in the run loop drives: it has the members the
contract (:mod:`tb_explore.contract`) reads, so the loop, the bag and the view treat it as
any strategy. What comes back is never unpickled: the strategy's process answers in packed
numbers or JSON (and raw float64 bytes for a plan), checked here field by field.

Budgets are wall-clock: ``run.strategy_start_timeout`` for the start (process, imports,
``__init__``), ``run.strategy_step_timeout`` per step; while numba compiles a kernel in a
step (the strategy's process says so), the step gets the start budget on top. A step over
budget ends the run as ``strategy_timeout``; an exception, ``sys.exit``, a bad value or the
process dying (a segfault: the signal is named) ends it as ``strategy_error`` with the
strategy's traceback (formatted in its process). The process is killed and reaped when the
run ends, with every process it started (its process group), also after Ctrl-C; on Linux it
also dies with the run's process.

The frames and the observation's encoding are :mod:`tb_explore.trial.strategy_wire`'s; the
strategy's process is :mod:`tb_explore.trial._isolated_child`.
"""

from __future__ import annotations

import ast
import contextlib
import importlib.util
import logging
import os
import pickle
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from tb_explore.contract import EXPLORED, STRATEGY_ERROR, STRATEGY_TIMEOUT
from tb_explore.control.base import Observation
from tb_explore.errors import StrategyError
from tb_explore.msgs import Twist, Vector3
from tb_explore.strategy import StrategyContext
from tb_explore.trial.strategy_wire import (
    COMPILING,
    ChannelClosedError,
    ChannelTimeoutError,
    FrameReader,
    ObservationEncoder,
    decode_reply,
    encode_request,
    send_frame,
)

log = logging.getLogger(__name__)

CHILD_MODULE = "tb_explore.trial._isolated_child"
MAX_REPLY = 64 * 2**20  # [bytes] a larger reply frame is a broken strategy process
CLOSE_BUDGET = 5.0  # [s] wall clock for the strategy's close() before its process is killed
INTERRUPT_GRACE = 1.0  # [s] wall clock for a step cut short by Ctrl-C to answer, or be killed
MAX_LOG_RECORDS = 100  # log records one reply may carry (the rest are counted, not shown)
MAX_LOG_TEXT = 2000  # [characters] of one forwarded log message


# --------------------------------------------------------------------------- the failures
class IsolatedStrategyError(Exception):
    """The isolated strategy failed: raised from the stand-in's constructor or ``step()``.

    ``stop_reason`` is ``strategy_error`` or ``strategy_timeout``; ``error`` the one-line
    ``"Type: message"`` (as an in-process failure is reported); ``user_traceback`` the
    strategy's traceback as its process formatted it (None when there is none: a signal, a
    timeout).
    """

    def __init__(
        self, error: str, user_traceback: str | None = None, stop_reason: str = ""
    ) -> None:
        super().__init__(error)
        self.error = error
        self.user_traceback = user_traceback
        self.stop_reason = stop_reason or STRATEGY_ERROR


# --------------------------------------------------------------------------- what to load
@dataclass(frozen=True)
class ChildTarget:
    """What the strategy's process loads: ``module:Class``, or a file's class from its text
    (the text travels: the file need not exist where the strategy runs)."""

    class_name: str
    module: str | None = None  # importable module name (kind "module")
    path: str | None = None  # absolute path the file was read from (kind "file")
    source: str | None = None  # ... and its text

    @property
    def spec(self) -> str:
        """``module:Class`` or ``path:Class``."""
        return f"{self.module or self.path}:{self.class_name}"


def _top_level_names(tree: ast.Module) -> set[str] | None:
    """Names a module binds at its top level; None when it may bind others (``import *``,
    ``globals()``), so that no class can be said to be missing."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and any(a.name == "*" for a in node.names):
            return None
        if isinstance(node, ast.Name) and node.id in ("globals", "vars", "setattr", "exec"):
            return None
    for node in tree.body:
        for sub in ast.walk(node) if isinstance(node, (ast.If, ast.Try, ast.With)) else [node]:
            if isinstance(sub, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                names.add(sub.name)
            elif isinstance(sub, (ast.Import, ast.ImportFrom)):
                names.update((a.asname or a.name).partition(".")[0] for a in sub.names)
            elif isinstance(sub, (ast.Assign, ast.AnnAssign, ast.AugAssign, ast.For)):
                targets = sub.targets if isinstance(sub, ast.Assign) else [sub.target]
                for target in targets:
                    names.update(n.id for n in ast.walk(target) if isinstance(n, ast.Name))
            elif isinstance(sub, ast.NamedExpr) and isinstance(sub.target, ast.Name):
                names.add(sub.target.id)
    return names


def _file_target(path: Path, source: str, class_name: str) -> ChildTarget:
    """A file's class as a target, checked without running the file: it compiles, and the
    class name is bound at its top level."""
    filename = str(path)
    try:
        tree = ast.parse(source, filename)
        compile(tree, filename, "exec")
    except SyntaxError as exc:
        raise StrategyError(
            f"strategy file '{filename}' has a syntax error at line {exc.lineno}: {exc.msg}"
        ) from None
    except ValueError as exc:  # null bytes
        raise StrategyError(f"strategy file '{filename}' cannot be compiled: {exc}") from None
    names = _top_level_names(tree)
    if names is not None and class_name not in names:
        found = sorted(
            n.name
            for n in tree.body
            if isinstance(n, ast.ClassDef)
            and any(isinstance(f, ast.FunctionDef) and f.name == "step" for f in n.body)
        )
        hint = f" (classes with a step method there: {', '.join(found)})" if found else ""
        raise StrategyError(f"strategy class '{class_name}' not found in file '{filename}'{hint}")
    return ChildTarget(class_name, path=filename, source=source)


def _module_target(value: str) -> ChildTarget:
    """``module:Class`` as a target; only the top-level package is looked up (nothing of the
    user's runs here)."""
    module_name, _, class_name = value.partition(":")
    if not module_name or not class_name:
        raise StrategyError(f"strategy '{value}': expected module:Class")
    top = module_name.partition(".")[0]
    try:
        found = importlib.util.find_spec(top) is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise StrategyError(f"strategy module '{module_name}' not found")
    return ChildTarget(class_name, module=module_name)


def _class_target(cls: type) -> ChildTarget:
    """A class object as a target: by its module when that is importable, else by its file."""
    from tb_explore.trial.registry import USER_MODULE_PREFIX

    if "<locals>" in cls.__qualname__:
        raise StrategyError(
            f"strategy class '{cls.__name__}' is defined inside a function and cannot run "
            "isolated: define it at the top of a file and pass 'file.py:Class'"
        )
    module = sys.modules.get(cls.__module__)
    file = getattr(module, "__file__", None)
    importable = (
        module is not None
        and cls.__module__ != "__main__"
        and not cls.__module__.startswith(USER_MODULE_PREFIX)
        and getattr(module, "__spec__", None) is not None
    )
    if importable:
        return ChildTarget(cls.__qualname__, module=cls.__module__)
    if not file:
        raise StrategyError(
            f"strategy class '{cls.__name__}' has no file to run isolated from (defined in "
            "a notebook or the interpreter?): save it to a file and pass 'file.py:Class'"
        )
    try:
        source = Path(file).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise StrategyError(f"strategy file '{file}' cannot be read: {exc}") from None
    return _file_target(Path(file).resolve(), source, cls.__qualname__)


def isolation_target(strategy: str | type, base_dir: Path | None = None) -> ChildTarget:
    """What the strategy's process should load for ``strategy`` (a name, ``file.py:Class``,
    ``module:Class`` or a class), checked without running any of the user's code: a file
    must exist and compile and bind the class's name, a module's top-level package must be
    installed. Every problem is a one-line StrategyError."""
    from tb_explore.trial.registry import (
        is_file_spec,
        read_strategy_file,
        registered_strategies,
        resolve_strategy,
    )

    if isinstance(strategy, type):
        if issubclass(strategy, IsolatedStrategy):
            return strategy.target
        if not callable(getattr(strategy, "step", None)):
            raise StrategyError(f"strategy class '{strategy.__name__}' has no step(obs) method")
        return _class_target(strategy)
    if not isinstance(strategy, str) or not strategy.strip():
        raise StrategyError(f"a strategy must be a name or module:Class, got {strategy!r}")
    text = strategy.strip()
    if is_file_spec(text):
        path, source, class_name = read_strategy_file(text, base_dir)
        return _file_target(path, source, class_name)
    if ":" in text:
        return _module_target(text)
    names = registered_strategies()
    if text not in names:
        resolve_strategy(text)  # raises its one-line "unknown strategy" error
    return _module_target(names[text])


def isolated_strategy(strategy: str | type, base_dir: Path | None = None) -> type:
    """A strategy class whose instances run ``strategy`` in their own process (see the
    module docstring); checked as :func:`isolation_target` checks it."""
    from tb_explore.trial.registry import strategy_label

    if os.name != "posix":
        raise StrategyError("running a strategy isolated needs Linux or macOS")
    if isinstance(strategy, type) and issubclass(strategy, IsolatedStrategy):
        return strategy
    return _bind(isolation_target(strategy, base_dir), strategy_label(strategy))


def isolated_from_source(source: str, path: str, class_name: str) -> type:
    """As :func:`isolated_strategy` for a file's class given by the file's text (a sweep
    task carries it: the file need not exist on the worker)."""
    from tb_explore.trial.registry import strategy_label

    target = _file_target(Path(path), source, class_name)
    return _bind(target, strategy_label(f"{path}:{class_name}"))


def _bind(target: ChildTarget, label: str) -> type:
    name = target.class_name.rpartition(".")[2]
    members = {"target": target, "label": label, "__module__": __name__}
    return type(name, (IsolatedStrategy,), members)


def strategy_for_run(
    strategy: str | type, isolate: bool, prestart: bool = False
) -> tuple[type, str]:
    """The class a run builds for ``strategy`` and the label it reports: an isolated
    stand-in when ``isolate`` (or when ``strategy`` is one already), checked without running
    the user's code, its process started at once when ``prestart``; else the strategy's own
    class, as the registry resolves it."""
    from tb_explore.trial.registry import resolve_strategy, strategy_label

    if isolate or (isinstance(strategy, type) and issubclass(strategy, IsolatedStrategy)):
        cls = isolated_strategy(strategy)
        if prestart:
            cls.prestart()
        return cls, cls.label
    return resolve_strategy(strategy), strategy_label(strategy)


# --------------------------------------------------------------------------- the process
def _signal_name(code: int) -> str:
    try:
        return signal.Signals(code).name
    except ValueError:
        return f"signal {code}"


def _reap(proc: subprocess.Popen[bytes], sock: socket.socket, workdir: str) -> None:
    """Kill the strategy's process group, reap the process, drop its folder (idempotent)."""
    with contextlib.suppress(OSError):
        sock.close()
    # the group outlives its leader while anything the strategy started runs in it (and
    # while it does, its id is no one else's)
    with contextlib.suppress(OSError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10.0)
    shutil.rmtree(workdir, ignore_errors=True)


def _child_environment() -> dict[str, str]:
    """The run's environment, with the folder the run's tb_explore came from first on
    PYTHONPATH (the strategy's process imports the same one, even when the run found it
    through a path of its own), unless that folder is a site-packages folder already."""
    import site

    root = str(Path(__file__).resolve().parents[2])
    sites = {str(Path(p).resolve()) for p in [*site.getsitepackages(), site.getusersitepackages()]}
    env = dict(os.environ)
    if root not in sites:
        path = env.get("PYTHONPATH")
        env["PYTHONPATH"] = root + (os.pathsep + path if path else "")
    return env


class StrategyProcess:
    """The strategy's process and the channel to it (the run's side)."""

    def __init__(self) -> None:
        if os.name != "posix":
            raise StrategyError("running a strategy isolated needs Linux or macOS")
        ours, theirs = socket.socketpair()
        self.workdir = tempfile.mkdtemp(prefix="tb_explore_strategy_")
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", CHILD_MODULE, str(theirs.fileno()), str(os.getpid())],
                pass_fds=(theirs.fileno(),),
                cwd=self.workdir,
                env=_child_environment(),
                stdin=subprocess.DEVNULL,
                start_new_session=True,  # the terminal's Ctrl-C is the run's to handle
            )
        except OSError as exc:
            ours.close()
            shutil.rmtree(self.workdir, ignore_errors=True)
            raise StrategyError(f"cannot start the strategy's process: {exc}") from None
        finally:
            theirs.close()
        self.sock = ours
        self.reader = FrameReader(ours, MAX_REPLY)
        self._finalizer = weakref.finalize(self, _reap, self.proc, ours, self.workdir)

    @property
    def alive(self) -> bool:
        """Whether the process has not been killed and reaped by the run."""
        return self._finalizer.alive

    def exit_description(self) -> str:
        """How the process ended (once the channel closed): its exit code or signal."""
        try:
            code = self.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            return "the strategy's process closed its channel"
        if code < 0:
            return f"the strategy's process died of {_signal_name(-code)}"
        return f"the strategy's process exited with code {code}"

    def kill(self) -> None:
        """Kill and reap the process and everything it started (idempotent)."""
        self._finalizer()


# --------------------------------------------------------------------------- the stand-in
def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what} is not a number")
    return float(value)


def _text(value: Any, what: str) -> str:
    if not isinstance(value, str):
        raise ValueError(f"{what} is not text")
    return value


class IsolatedStrategy:
    """The run's stand-in for a strategy running in its own process.

    Built like any strategy (``cls(ctx)``); its members are the contract's, filled from the
    strategy's report after each step (``plan`` and ``goal`` are fetched when first read,
    and then sent along with every step). A failure to start (import, ``__init__``) is
    raised from the constructor, as the strategy's own constructor would raise it.
    """

    target: ClassVar[ChildTarget]  # what the strategy's process loads
    label: ClassVar[str]  # the strategy's label in the run's record (as in-process)
    _pending: ClassVar[StrategyProcess | None] = None  # started ahead (see ``prestart``)

    @classmethod
    def prestart(cls) -> None:
        """Start the strategy's process now: it loads the strategy's code while the run
        loads the world and builds the simulator; the next instance takes it over."""
        if cls._pending is not None:
            return
        process = StrategyProcess()
        try:
            send_frame(process.sock, encode_request("load", pickle.dumps(cls._load_request())))
        except ChannelClosedError:
            process.kill()
            return
        cls._pending = process

    @classmethod
    def _load_request(cls) -> dict[str, Any]:
        """What the strategy's process needs to load the strategy's code."""
        cwd = os.getcwd()
        return {
            "target": cls.target,
            "sys_path": [p or cwd for p in sys.path],  # as a spawned process gets it
            "log_level": min(
                logging.getLogger("tb_explore.user").getEffectiveLevel(),
                logging.getLogger().getEffectiveLevel(),
            ),
        }

    def __init__(self, ctx: StrategyContext) -> None:
        run = ctx.config.run
        self.step_budget = float(run.strategy_step_timeout)  # [s] wall clock
        self.start_budget = float(run.strategy_start_timeout)  # [s] wall clock
        self.name = self.target.class_name.rpartition(".")[2]
        self.state = "running"
        self.done = False
        self.stop_reason = EXPLORED
        self.done_time: float | None = None
        self.unreachable: tuple[tuple[float, float, float], ...] | None = None
        self._plan: np.ndarray | None = None
        self._goal: tuple[float, float] | None = None
        self._shown = True  # plan and goal are this tick's
        self._watched = False  # someone reads plan or goal: send them with every step
        # [s] wall time the steps took in the strategy's process (as it measured them)
        self.own_time = 0.0
        self._failure: IsolatedStrategyError | None = None
        self._in_flight = False  # a request sent, its reply not yet read
        self._encoder = ObservationEncoder()
        cls = type(self)
        process, cls._pending = cls._pending, None
        self._process = process if process is not None and process.alive else StrategyProcess()
        init = {
            **cls._load_request(),
            "params": dict(ctx.params),
            "config": ctx.config,
            "seed": ctx.seed,
            "camera_offset": ctx.camera_offset,
        }
        try:
            self._request(("init", pickle.dumps(init, protocol=5)), self.start_budget, "start")
        except BaseException:  # the run records the failure; nothing of the process stays
            self._process.kill()
            raise

    # ------------------------------------------------------------------ contract members
    def step(self, obs: Observation) -> Twist:
        """Send ``obs`` to the strategy, return its command (IsolatedStrategyError when it
        failed, hung or died)."""
        if self._failure is not None:
            raise self._failure
        request = ("step", self._watched, self._encoder.encode(obs))
        what = f"step() at t={obs.stamp:.1f} s"
        reply = self._request(request, self.step_budget, what)
        self._shown = self._watched
        if "cmd" not in reply:
            raise self._fail(f"StrategyProcessError: a reply without a command to {what}")
        cmd = reply["cmd"]
        return Twist(Vector3(*cmd[:3]), Vector3(*cmd[3:]))

    @property
    def plan(self) -> np.ndarray | None:
        """The strategy's plan, world points (N, 2) [m] (as ``contract.read_plan`` reads it)."""
        self._show()
        return self._plan

    @property
    def goal(self) -> tuple[float, float] | None:
        """The strategy's goal, world (x, y) [m] (as ``contract.read_plan`` reads it)."""
        self._show()
        return self._goal

    def close(self) -> None:
        """Let the strategy's ``close()`` run (within ``CLOSE_BUDGET``), then kill and reap
        its process."""
        try:
            if self._process.alive:
                if self._in_flight:  # Ctrl-C arrived during a step: its reply comes first
                    grace = min(INTERRUPT_GRACE, self.step_budget)
                    self._receive(grace, "the step under way at the interruption")
                self._request(("close",), min(CLOSE_BUDGET, self.step_budget), "close()")
        except IsolatedStrategyError as exc:
            log.warning("strategy close() failed: %s", exc.error)
        finally:
            self._process.kill()

    # ------------------------------------------------------------------ the channel
    def _show(self) -> None:
        """Fetch this tick's plan and goal unless they came with the step."""
        self._watched = True
        if self._shown or self._failure is not None or not self._process.alive:
            return
        self._shown = True
        with contextlib.suppress(IsolatedStrategyError):  # watching never ends a run
            self._request(("plan",), self.step_budget, "plan")

    def _request(self, request: tuple[Any, ...], budget: float, what: str) -> dict[str, Any]:
        """Send one request and read its reply (see ``_receive``)."""
        if not self._process.alive:
            raise self._fail(f"StrategyProcessDied: the strategy's process is gone ({what})")
        try:
            send_frame(self._process.sock, encode_request(*request))
        except ChannelClosedError:
            raise self._fail(
                f"StrategyProcessDied: {self._process.exit_description()} (before {what})"
            ) from None
        self._in_flight = True
        return self._receive(budget, what)

    def _fail(self, error: str, stop_reason: str = STRATEGY_ERROR) -> IsolatedStrategyError:
        """Kill the process; the failure to raise (kept: later steps raise it again)."""
        self._process.kill()
        self._failure = IsolatedStrategyError(error, stop_reason=stop_reason)
        return self._failure

    def _receive(self, budget: float, what: str) -> dict[str, Any]:
        """The reply to the request in flight, applied to this stand-in's members; every way
        the strategy's process can fail is an IsolatedStrategyError."""
        deadline = time.monotonic() + budget
        cap = deadline + self.start_budget  # numba compiling adds at most this much
        try:
            while True:
                head, body = self._process.reader.read(deadline)
                if head != COMPILING:
                    break
                deadline = min(cap, max(deadline, time.monotonic() + self.start_budget))
        except ChannelTimeoutError:
            self._in_flight = False
            key = "start" if what == "start" else "step"
            raise self._fail(
                f"StrategyTimeout: {what} took longer than {budget:g} s of wall time "
                f"(run.strategy_{key}_timeout)",
                STRATEGY_TIMEOUT,
            ) from None
        except ChannelClosedError:
            self._in_flight = False
            raise self._fail(
                f"StrategyProcessDied: {self._process.exit_description()} during {what}"
            ) from None
        except ValueError as exc:
            self._in_flight = False
            raise self._fail(f"StrategyProcessError: {exc} during {what}") from None
        self._in_flight = False  # (a Ctrl-C above leaves the reply to close())
        try:
            reply = self._apply(decode_reply(head), body)
        except (ValueError, TypeError, KeyError, IndexError, RecursionError) as exc:
            raise self._fail(
                f"StrategyProcessError: a malformed reply during {what}: {exc}"
            ) from None
        if "error" in reply:
            self._failure = IsolatedStrategyError(reply["error"], reply.get("traceback"))
            raise self._failure
        return reply

    def _apply(self, reply: Any, body: bytes) -> dict[str, Any]:
        """Check a reply and copy its report into this stand-in's members."""
        if not isinstance(reply, dict):
            raise ValueError("not a mapping")
        self._forward_logs(reply.get("logs", ()))
        if "error" in reply:
            _text(reply["error"], "error")
            if reply.get("traceback") is not None:
                _text(reply["traceback"], "traceback")
            return reply
        if "took" in reply:
            self.own_time += max(0.0, _number(reply["took"], "took"))
        if "cmd" in reply:
            cmd = reply["cmd"]
            if not isinstance(cmd, list) or len(cmd) != 6:
                raise ValueError("cmd is not 6 numbers")
            reply["cmd"] = [_number(v, "cmd") for v in cmd]
        if "name" in reply:
            self.name = _text(reply["name"], "name")
        if "state" in reply:
            self.state = _text(reply["state"], "state")
        if "done" in reply:
            self.done = reply["done"] is True
        if "ending" in reply:
            reason, when, left = reply["ending"]
            self.stop_reason = _text(reason, "stop_reason")
            self.done_time = _number(when, "done_time")
            self.unreachable = None
            if left is not None:
                self.unreachable = tuple(
                    (_number(x, "unreachable"), _number(y, "unreachable"), _number(n, "length"))
                    for x, y, n in left
                )
        if "plan" in reply:
            n = reply["plan"]
            if n is None:
                self._plan = None
            else:
                if isinstance(n, bool) or not isinstance(n, int) or len(body) != 16 * n:
                    raise ValueError("the plan's size")
                self._plan = np.frombuffer(body, dtype="<f8").reshape(n, 2).copy()
        if "goal" in reply:
            goal = reply["goal"]
            self._goal = None
            if goal is not None:
                self._goal = (_number(goal[0], "goal"), _number(goal[1], "goal"))
        return reply

    def _forward_logs(self, records: Any) -> None:
        """Log the strategy's forwarded records here, under their own logger names."""
        if not isinstance(records, list):
            return
        for item in records[:MAX_LOG_RECORDS]:
            if not (isinstance(item, list) and len(item) == 3):
                continue
            level, name, text = item
            if isinstance(level, int) and isinstance(name, str) and isinstance(text, str):
                logging.getLogger(name[:200] or "tb_explore.user").log(
                    level, "%s", text[:MAX_LOG_TEXT]
                )
