"""Start node processes, wait for their readiness line, and supervise them.

A node announces itself on stdout with one line ``HIL-READY <name>`` once its buses are open,
and ends with one line ``HIL-SUMMARY <json>``. The supervisor never sleeps to synchronise: it
waits for those lines. If one child dies (non-zero exit, or exit before the others are done),
the others are stopped cleanly (SIGTERM, then SIGKILL after a grace period) and the run is
marked failed with the reason. The children run in sessions of their own (a Ctrl-C meant for
the supervisor does not reach them half-way), so the supervisor itself turns SIGINT, SIGTERM
and SIGHUP into that same clean stop: no node is left running when the supervisor is told to
go, and each one still closes its log and prints its summary.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import subprocess
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import IO, Any

from hil.runtime.signals import StopSignals

READY_PREFIX = "HIL-READY"
SUMMARY_PREFIX = "HIL-SUMMARY"


@dataclass
class Child:
    """One supervised process and what it printed."""

    name: str
    argv: list[str]
    proc: subprocess.Popen[str] | None = None
    ready: bool = False
    summary: dict[str, Any] | None = None
    lines: list[str] = field(default_factory=list)
    returncode: int | None = None


@dataclass
class RunOutcome:
    """How a supervised run ended (``signum``: the signal that stopped it, if one did)."""

    ok: bool
    reason: str
    children: dict[str, Child]
    signum: int | None = None


#: How often a supervisor waiting for its children's lines looks at its stop event, s.
POLL_S = 0.1


def _poll(deadline: float | None) -> float:
    """How long to wait for the next line: `POLL_S`, less near ``deadline``."""
    if deadline is None:
        return POLL_S
    return max(0.01, min(POLL_S, deadline - time.monotonic()))


class Supervisor:
    """Run ``children`` as OS processes until all finish or one fails.

    Parameters
    ----------
    children : sequence of (name, argv)
        Started in order; each is started only after the previous one printed its ready line,
        so a consumer is listening before its producer starts.
    ready_timeout_s : float
        Wall time a child may take to print ``HIL-READY``.
    primary : str, optional
        When this child ends successfully the run is over: the others get SIGTERM (nodes
        close their logs and print their summary on it) and must then exit with status 0.
    grace_s : float
        Time between SIGTERM and SIGKILL when stopping a child.
    """

    def __init__(
        self,
        children: Sequence[tuple[str, list[str]]],
        *,
        ready_timeout_s: float = 120.0,
        grace_s: float = 5.0,
        env: dict[str, str] | None = None,
        primary: str | None = None,
    ) -> None:
        self.children = {name: Child(name, list(argv)) for name, argv in children}
        self.primary = primary
        self.ready_timeout_s = ready_timeout_s
        self.grace_s = grace_s
        self.env = env
        self._events: queue.Queue[tuple[str, str | None]] = queue.Queue()
        self._open_streams: set[str] = set()  # children whose stdout is still open
        self._stop = threading.Event()  # set by a stop signal (`run`)

    def _pump(self, child: Child, stream: IO[str]) -> None:
        for line in stream:
            self._events.put((child.name, line.rstrip("\n")))
        self._events.put((child.name, None))

    def _start(self, child: Child) -> None:
        child.proc = subprocess.Popen(
            child.argv,
            stdout=subprocess.PIPE,
            stderr=None,
            text=True,
            env=self.env,
            start_new_session=True,
        )
        assert child.proc.stdout is not None
        self._open_streams.add(child.name)
        threading.Thread(target=self._pump, args=(child, child.proc.stdout), daemon=True).start()

    def _handle(self, name: str, line: str) -> None:
        child = self.children[name]
        child.lines.append(line)
        if line.startswith(READY_PREFIX):
            child.ready = True
        elif line.startswith(SUMMARY_PREFIX):
            try:
                child.summary = json.loads(line[len(SUMMARY_PREFIX) :].strip())
            except json.JSONDecodeError:
                child.summary = {"error": "unreadable summary line"}

    def stop_all(self) -> None:
        """SIGTERM every live child, then SIGKILL whatever is left after the grace period."""
        live = [c for c in self.children.values() if c.proc and c.proc.poll() is None]
        for c in live:
            assert c.proc is not None
            with contextlib.suppress(ProcessLookupError):
                os.killpg(c.proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + self.grace_s
        for c in live:
            assert c.proc is not None
            try:
                c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(c.proc.pid, signal.SIGKILL)
                c.proc.wait()
        for c in self.children.values():
            if c.proc is not None:
                c.returncode = c.proc.returncode

    def run(self, timeout_s: float | None = None) -> RunOutcome:
        """Start the children in order and supervise them to the end.

        From the main thread, a SIGINT, SIGTERM or SIGHUP ends the run as a failure
        (``signum`` set) once every child was stopped and its last lines were read.
        """
        with StopSignals() as signals:
            self._stop = signals.event
            try:
                outcome = self._run(timeout_s)
                if signals.signum is not None:
                    self.stop_all()
                    self._drain(time.monotonic() + self.grace_s)
                    return RunOutcome(False, signals.reason, self.children, signals.signum)
                return outcome
            finally:
                self.stop_all()

    def _wait_ready(self, child: Child, deadline: float) -> str | None:
        while not child.ready:
            if self._stop.is_set():
                return "stopped"
            try:
                name, line = self._events.get(timeout=_poll(deadline))
            except queue.Empty:
                if time.monotonic() < deadline:
                    continue
                return f"{child.name} did not become ready within {self.ready_timeout_s:g} s"
            if line is None:
                proc = self.children[name].proc
                code = proc.wait() if proc else None
                return f"{name} exited (status {code}) before it was ready"
            self._handle(name, line)
        return None

    def _run(self, timeout_s: float | None) -> RunOutcome:
        for child in self.children.values():
            self._start(child)
            failure = self._wait_ready(child, time.monotonic() + self.ready_timeout_s)
            if failure:
                return RunOutcome(False, failure, self.children)
        open_streams = self._open_streams
        end = None if timeout_s is None else time.monotonic() + timeout_s
        while open_streams and not self._stop.is_set():
            try:
                name, line = self._events.get(timeout=_poll(end))
            except queue.Empty:
                if end is not None and time.monotonic() >= end:
                    return RunOutcome(False, f"run exceeded {timeout_s:g} s", self.children)
                continue
            if line is not None:
                self._handle(name, line)
                continue
            open_streams.discard(name)
            child = self.children[name]
            assert child.proc is not None
            child.returncode = child.proc.wait()
            if child.returncode != 0:
                return RunOutcome(
                    False, f"{name} failed (exit status {child.returncode})", self.children
                )
            if child.summary is None:
                return RunOutcome(False, f"{name} exited without a summary", self.children)
            if name == self.primary:
                return self._finish()
        if self._stop.is_set():
            return RunOutcome(False, "stopped", self.children)
        return RunOutcome(True, "ok", self.children)

    def _drain(self, deadline: float) -> None:
        """Read the children's last lines until their streams close or ``deadline`` passes."""
        while self._open_streams and time.monotonic() < deadline:
            try:
                name, line = self._events.get(timeout=0.1)
            except queue.Empty:
                continue
            if line is None:
                self._open_streams.discard(name)
            else:
                self._handle(name, line)

    def _finish(self) -> RunOutcome:
        """The primary is done: stop the others and collect their last lines and status."""
        self.stop_all()
        self._drain(time.monotonic() + self.grace_s)
        for c in self.children.values():
            if c.returncode not in (0, None):
                return RunOutcome(
                    False, f"{c.name} failed on stop (exit status {c.returncode})", self.children
                )
            if c.summary is None:
                return RunOutcome(False, f"{c.name} exited without a summary", self.children)
        return RunOutcome(True, "ok", self.children)
