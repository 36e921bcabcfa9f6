"""The strategy's process of an isolated run: ``python -m tb_explore.trial._isolated_child FD PID``.

``FD`` is its end of the channel to the run (process ``PID``). It reads the start request
(the strategy's code, params, config, seed, camera offset), loads and builds the strategy,
then answers one request at a time: ``step`` with the command and the strategy's report,
``close`` after calling the strategy's ``close()``. Every failure of the user's code (an
exception, ``sys.exit``, a value the contract refuses) is answered with its one-line
description and traceback; after one, only ``close`` is served. The wire format is
:mod:`tb_explore.trial.isolation`'s.
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import signal
import socket
import sys
import threading
import time
import traceback
from typing import Any

import numpy as np

from tb_explore.contract import (
    check_twist,
    close_strategy,
    read_done,
    read_ending,
    read_name,
    read_plan,
    read_state,
)
from tb_explore.strategy import StrategyContext
from tb_explore.trial.isolation import MAX_LOG_RECORDS, MAX_LOG_TEXT, ChildTarget
from tb_explore.trial.strategy_wire import (
    COMPILING,
    ChannelClosedError,
    FrameReader,
    ObservationDecoder,
    decode_request,
    encode_reply,
    send_frame,
)

PR_SET_PDEATHSIG = 1  # prctl(2) option: a signal this process gets when its parent dies


def _die_with_parent(parent: int) -> None:
    """On Linux, have the kernel kill this process when the run's process dies."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the run ended before the request above took effect
        os._exit(1)


class LogForwarder(logging.Handler):
    """Keeps this process's log records for the next reply (the run logs them)."""

    def __init__(self) -> None:
        super().__init__()
        self.records: list[list[Any]] = []
        self.dropped = 0

    def emit(self, record: logging.LogRecord) -> None:
        """Keep ``record`` as (level, logger name, message)."""
        if len(self.records) >= MAX_LOG_RECORDS:
            self.dropped += 1
            return
        try:
            text = record.getMessage()
        except Exception as exc:  # a bad format string of the user's
            text = f"{record.msg!r} (unformattable: {exc})"
        self.records.append([record.levelno, record.name, text[:MAX_LOG_TEXT]])

    def take(self) -> list[list[Any]]:
        """The records kept since the last call."""
        out, self.records = self.records, []
        if self.dropped:
            out.append([logging.WARNING, "tb_explore.user", f"{self.dropped} log records dropped"])
            self.dropped = 0
        return out


def _user_traceback(exc: BaseException) -> str:
    """The traceback of ``exc`` from the user's own frames (those of this module, the
    registry that loads the strategy and the contract that reads it are left out)."""
    from tb_explore import contract
    from tb_explore.trial import registry

    ours = (__file__, registry.__file__, contract.__file__)
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename not in ours]
    head = ["Traceback (most recent call last):\n", *traceback.format_list(frames)]
    return "".join((head if frames else []) + traceback.format_exception_only(type(exc), exc))


def _describe(exc: BaseException) -> str:
    """``"Type: message"`` (just ``"Type"`` without a message), as the run reports a failure."""
    text = "" if isinstance(exc, SystemExit) and exc.code is None else str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _load(target: ChildTarget) -> type:
    """The strategy class ``target`` names (raises what loading raises)."""
    from tb_explore.trial.registry import load_class_from_source, resolve_strategy

    if target.source is not None and target.path is not None:
        cls = load_class_from_source(target.source, target.path, target.class_name)
    else:
        module, _, qualname = f"{target.module}:{target.class_name}".partition(":")
        head, _, rest = qualname.partition(".")
        cls = resolve_strategy(f"{module}:{head}")
        for part in rest.split(".") if rest else ():
            cls = getattr(cls, part)
    return cls


class CompileNotices:
    """Tells the run each time numba starts compiling here (a kernel's first call after an
    install, or the strategy's own kernels): the run then extends the step's budget."""

    def __init__(self, send: Any) -> None:
        self.send = send  # sends one frame head
        self.installed = False
        self.depth = 0  # compilations under way (numba compiles callees inside callers)

    def install(self) -> None:
        """Listen to numba's compile events, once numba has been imported."""
        if self.installed or "numba" not in sys.modules:
            return
        self.installed = True
        with contextlib.suppress(Exception):  # numba's event API is numba's: never fail on it
            from numba.core import event

            notices = self

            class Listener(event.Listener):
                def on_start(self, ev: Any) -> None:
                    if notices.depth == 0:
                        notices.send(COMPILING)
                    notices.depth += 1

                def on_end(self, ev: Any) -> None:
                    notices.depth = max(0, notices.depth - 1)

            event.register("numba:compile", Listener())


class Served:
    """The strategy being served and what it reported last."""

    def __init__(self, sock: socket.socket, logs: LogForwarder) -> None:
        self.sock = sock
        self.logs = logs
        self.send_lock = threading.Lock()  # numba may compile in the strategy's threads
        self.notices = CompileNotices(self.send_head)
        self.agent: Any = None
        self.cls: Any = None  # the strategy's class, once loaded
        self.load_error: BaseException | None = None
        self.decoder = ObservationDecoder()
        self.plan: np.ndarray | None = None
        self.goal: tuple[float, float] | None = None
        self.failed = False

    def send_head(self, head: bytes, body: bytes = b"") -> None:
        """Send one frame (from any thread)."""
        with self.send_lock:
            send_frame(self.sock, head, body)

    def reply(self, fields: dict[str, Any], body: bytes = b"") -> None:
        """Send ``fields`` and ``body`` with the log records since the last reply."""
        logs = self.logs.take()
        if logs:
            fields["logs"] = logs
        self.send_head(encode_reply(fields), body)

    def fail(self, exc: BaseException) -> None:
        """Answer with the failure ``exc``; only ``close`` is served after it."""
        self.failed = True
        self.reply({"error": _describe(exc), "traceback": _user_traceback(exc)})

    def load(self, request: dict[str, Any]) -> None:
        """Load the strategy's class (a failure is kept for the start request to tell)."""
        logging.getLogger().setLevel(request["log_level"])
        sys.path[:] = request["sys_path"]
        try:
            self.cls = _load(request["target"])
        except BaseException as exc:  # the user's module failed, however it did
            self.load_error = exc
            return
        self.notices.install()
        if "tb_explore.core.planning" in sys.modules:  # it plans: load numba's kernels now,
            # while the run builds its simulator, not in the strategy's __init__ (the same
            # kernels, so nothing else changes)
            from tb_explore.core.planning import load_compiled_kernels

            with contextlib.suppress(Exception):
                load_compiled_kernels()

    def start(self, init: dict[str, Any]) -> None:
        """Build the strategy as the run would (same context, same seed)."""
        if self.cls is None and self.load_error is None:
            self.load(init)
        if self.load_error is not None:
            raise self.load_error
        ctx = StrategyContext(
            rng=np.random.default_rng(init["seed"]),
            params=init["params"],
            config=init["config"],
            seed=init["seed"],
            camera_offset=init["camera_offset"],
        )
        self.agent = self.cls(ctx)
        self.notices.install()
        self.reply({"name": read_name(self.agent)})

    def step(self, parts: tuple[Any, ...], watched: bool) -> None:
        """One step: the command and the report (with the plan and goal when ``watched``)."""
        t0 = time.perf_counter()
        self.notices.install()
        obs = self.decoder.decode(parts)
        cmd = check_twist(self.agent.step(obs))
        fields: dict[str, Any] = {
            "cmd": [cmd.linear.x, cmd.linear.y, cmd.linear.z, cmd.angular.x, cmd.angular.y]
            + [cmd.angular.z],
            "state": read_state(self.agent),
        }
        done = read_done(self.agent)
        fields["done"] = done
        if done:
            ending = read_ending(self.agent, obs.stamp)
            fields["ending"] = [ending.reason, ending.time, ending.unreachable]
        body = self.show(fields) if watched else b""
        fields["took"] = time.perf_counter() - t0  # [s] wall time of the step in here
        self.reply(fields, body)

    def show(self, fields: dict[str, Any]) -> bytes:
        """Add the plan and goal to ``fields`` where they changed; the plan's bytes."""
        plan, goal = read_plan(self.agent)
        body = b""
        if not _same_plan(plan, self.plan):
            self.plan = plan
            fields["plan"] = None if plan is None else len(plan)
            if plan is not None:
                body = np.ascontiguousarray(plan, dtype="<f8").tobytes()
        if goal != self.goal:
            self.goal = goal
            fields["goal"] = goal
        return body

    def close(self) -> None:
        """Call the strategy's ``close()`` and answer."""
        failure = close_strategy(self.agent) if self.agent is not None else None
        self.reply({"closed": True} if failure is None else {"error": failure, "traceback": None})


def _same_plan(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and bool(np.array_equal(a, b))


def serve(sock: socket.socket) -> None:
    """Answer the run's requests until it asks to close or goes away."""
    logs = LogForwarder()
    root = logging.getLogger()
    root.handlers[:] = [logs]
    served = Served(sock, logs)
    reader = FrameReader(sock)
    while True:
        try:
            head, _ = reader.read()
        except ChannelClosedError:
            return
        request = decode_request(head)
        kind = request[0]
        if kind == "close":
            served.close()
            return
        if served.failed:
            continue
        try:
            if kind == "step":
                served.step(request[2], request[1])
            elif kind == "plan":
                fields: dict[str, Any] = {}
                body = served.show(fields)
                served.reply(fields, body)
            elif kind == "load":
                served.load(pickle.loads(request[1]))  # noqa: S301 - from the run
            elif kind == "init":
                served.start(pickle.loads(request[1]))  # noqa: S301 - from the run
        except BaseException as exc:  # the user's code failed, however it did
            served.fail(exc)


def main(argv: list[str]) -> int:
    """Entry point: serve the run on the channel ``argv[0]`` (a file descriptor)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the run's to handle
    fd, parent = int(argv[0]), int(argv[1])
    _die_with_parent(parent)
    sock = socket.socket(fileno=fd)
    try:
        serve(sock)
    except (ChannelClosedError, BrokenPipeError, ConnectionResetError):
        pass  # the run went away
    finally:
        with contextlib.suppress(OSError):
            sock.close()
    os._exit(0)  # no interpreter teardown: the user's atexit hooks and threads end here


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
