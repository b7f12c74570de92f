"""`LogWriter`: the non-blocking MCAP logger of the nodes.

The caller's ``log_*`` methods only append a tuple to a bounded deque: no lock, no I/O, no
serialisation. A background thread serialises to JSON, writes zstd-compressed chunks and
flushes the file every ``flush_period_s`` (0.5 s by default), so a SIGKILL loses at most the
last flush period plus the queue backlog; ``hil log recover`` rebuilds the file. When the queue
is full the item is counted as dropped and, once the queue has room again, a ``drop`` event is
written to ``/events``. The file is finished properly by `LogWriter.close`, by the signal
handlers of `install_signal_handlers` (SIGINT, SIGTERM) and, failing both, when the interpreter
exits normally (the writer thread notices the main thread has ended).

Setup calls (`LogWriter.register_json_topic`, `LogWriter.add_dbc`, `LogWriter.add_metadata`,
`LogWriter.add_attachment`) bypass the bound and are never dropped.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from types import FrameType
from typing import IO, Any, Final

import can

from hil import __version__
from hil.errors import DbcError, LogFileError, NodeError
from hil.logs import frames
from hil.logs.chunks import ChunkedWriter
from hil.logs.dbcs import FrameDecoder, attachment_name, load_dbc
from hil.logs.logproc import DROPS, SYNC, WriterProcess
from hil.logs.schemas import (
    CONTROLLER_LOOP_SCHEMA,
    CONTROLLER_LOOP_TOPIC,
    CONTROLLER_STATE_SCHEMA,
    CONTROLLER_STATE_TOPIC,
    DBC_MEDIA_TYPE,
    EMULATOR_TRUTH_SCHEMA,
    EMULATOR_TRUTH_TOPIC,
    EVENTS_TOPIC,
    LOG_SCHEMA,
    PROFILE,
    WRITER_STATS_METADATA,
    EventKind,
    LogLevel,
    bus_name,
    decoded_message_schema,
    decoded_topic,
)
from hil.logs.sink import ATTACHMENT, DECODER, EVENT, FRAME, JSON, METADATA, REGISTER, Sink

LIBRARY: Final = f"hil-4sps/{__version__}"


_KNOWN_SCHEMAS: Final = {
    CONTROLLER_STATE_TOPIC: CONTROLLER_STATE_SCHEMA,
    CONTROLLER_LOOP_TOPIC: CONTROLLER_LOOP_SCHEMA,
    EMULATOR_TRUTH_TOPIC: EMULATOR_TRUTH_SCHEMA,
}
_KINDS: Final = frozenset(
    {EventKind.INFO, EventKind.CHECK_FAILURE, EventKind.FAULT, EventKind.STATE, EventKind.DROP}
)

_IDLE_WAIT_S: Final = 0.005
_BATCH: Final = 16
"""Queue items written between two GIL hand-overs (some 0.1 ms of work)."""
_SEND_BATCH: Final = 8192
"""Most queue items per batch sent to a writer process."""
_PUMP_BATCH: Final = 2048
"""Most queue items per batch of `LogWriter.pump` (a real-time cycle queues some 35; a
non-blocking pump sends one batch per call)."""
_FORWARD_PERIOD_S: Final = 0.05
"""Time between two batches to a writer process while it keeps up: each batch takes the GIL
from the loop once (a hand-over costs the loop a wake-up on a busy machine)."""
SYNC_TIMEOUT_S: Final = 30.0
"""How long `LogWriter.sync` waits for the writer process by default [s] (its start takes ~1 s
here, tens under emulation)."""


class _BusListener(can.Listener):
    """Feeds a python-can Notifier's frames of one bus into a `LogWriter`."""

    def __init__(self, writer: LogWriter, bus: str) -> None:
        self._writer = writer
        self._bus = bus

    def on_message_received(self, msg: can.Message) -> None:
        self._writer.log_can_message(self._bus, msg)


class LogWriter(can.Listener):
    """Non-blocking MCAP log of frames, decoded signals, node internals, events and metadata.

    Parameters
    ----------
    output : str, Path or binary file
        Destination (a path is created/truncated; a file object is left open on close).
    max_queue : int
        Bound of the queue between the callers and the writer thread [items].
    flush_period_s : float
        Longest time between two flushes of complete chunks to the OS [s].
    chunk_size : int
        Uncompressed size at which a chunk is closed early [bytes].
    channel_names : mapping, optional
        python-can channel (as ``str``) -> logical bus name, for `on_message_received`.
    process : bool
        Serialise in a child process (`hil.logs.logproc`): the background thread then only
        pickles the queued items and pipes them over (~0.2 us per item instead of ~5 us per
        frame on the caller's GIL). Needs ``output`` to be a path.
    pumped : bool
        With ``process``: no forwarding thread while the log is open; the caller hands the
        queue to the child with `pump` (a real-time loop does so after each cycle, in its own
        slack, so no second thread takes the GIL at the loop's wake-up; a lockstep loop every
        few steps with ``block=True``, losing nothing); `close` forwards the rest.

    Notes
    -----
    A context manager; `close` (= `stop`) drains the queue and finishes the file. With several
    producer threads the drop count is approximate (unsynchronised increments). With
    ``process=True``, `written` and `errors` are known once `close` has returned.
    """

    def __init__(
        self,
        output: str | Path | IO[bytes],
        *,
        max_queue: int = 100_000,
        flush_period_s: float = 0.5,
        chunk_size: int = 256 * 1024,
        channel_names: Mapping[str, str] | None = None,
        process: bool = False,
        pumped: bool = False,
    ) -> None:
        if process and not isinstance(output, str | Path):
            raise LogFileError("LogWriter: process=True needs a file path, not a file object")
        if pumped and not process:
            raise LogFileError("LogWriter: pumped=True needs process=True")
        if max_queue < 1 or not flush_period_s > 0:
            raise LogFileError(
                f"LogWriter: max_queue must be >= 1 and flush_period_s > 0, got {max_queue}, "
                f"{flush_period_s}"
            )
        self.path = str(output) if isinstance(output, str | Path) else None
        try:
            self._file: IO[bytes] = (
                open(output, "wb")  # noqa: SIM115 - closed by the writer thread
                if isinstance(output, str | Path)
                else output
            )
        except OSError as err:
            raise LogFileError(f"cannot create log file {output}: {err.strerror}") from err
        self._owns_file = isinstance(output, str | Path)
        self._queue: deque[tuple[Any, ...]] = deque()
        self._max_queue = max_queue
        self._yield_below = max(1, max_queue // 10)  # backlog above which the writer keeps on
        self._flush_period_s = flush_period_s
        self._channel_names = dict(channel_names or {})
        self._bus_of_channel: dict[object, str] = {}
        self._next_id = 0
        self._topic_ids: dict[str, int] = {}
        self._decoded_ids: dict[str, int] = {}
        self._decoded_shapes: dict[str, tuple[int, tuple[str, ...]]] = {}
        self._closed = False
        self._failed: BaseException | None = None
        #: Items refused because the queue was full (or the writer closed or failed).
        self.dropped = 0
        self._decoder_dbs: dict[str, list[tuple[str | None, Any]]] = {}
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hil-log-writer", daemon=False)
        events_id = self._register(EVENTS_TOPIC, LOG_SCHEMA)
        self._sink: Sink | None = None
        self._proc: WriterProcess | None = None
        self._result: dict[str, Any] = {}  # the writer process's final figures
        if process:
            try:
                fd = self._file.fileno()
                self._proc = WriterProcess(fd, chunk_size, flush_period_s, events_id)
            finally:
                self._file.close()  # the child writes through its own descriptor
        else:
            self._mcap = ChunkedWriter(self._file, chunk_size=chunk_size)
            self._mcap.start(profile=PROFILE, library=LIBRARY)
            self._sink = Sink(self._mcap, events_id, self._decoded_ids)
        self._pumped = pumped
        self._pending = b""  # the unwritten tail of a batch `pump` could not write at once
        self._pending_n = 0  # the items of that batch
        self._sync_token = 0
        if not pumped:
            self._thread.start()

    @property
    def writer_pid(self) -> int | None:
        """The writer process's id, None when this log is written in a thread."""
        return None if self._proc is None else self._proc.pid

    @property
    def written(self) -> dict[str, int]:
        """Items written so far, per topic (updated by the writer thread or, with a writer
        process, at `close`)."""
        if self._sink is not None:
            return self._sink.written
        return dict(self._result.get("written", {}))

    @property
    def errors(self) -> int:
        """Items that could not be written (bad time, value not JSON); see ``fault`` events."""
        if self._sink is not None:
            return self._sink.errors
        return int(self._result.get("errors", 0))

    # ------------------------------------------------------------------ setup (never dropped)
    def _register(self, topic: str, schema: Mapping[str, Any]) -> int:
        if topic in self._topic_ids:
            raise LogFileError(f"topic {topic} is already registered in this log")
        self._next_id += 1
        self._topic_ids[topic] = self._next_id
        self._queue.append((REGISTER, self._next_id, topic, dict(schema)))
        return self._next_id

    def register_json_topic(self, topic: str, schema: Mapping[str, Any]) -> int:
        """Declare a JSON topic (e.g. ``/controller/state``); returns its id for `log`.

        Parameters
        ----------
        topic : str
            Topic name, starting with ``/``.
        schema : mapping
            Its jsonschema; ``title`` becomes the MCAP schema name.
        """
        if not topic.startswith("/"):
            raise LogFileError(f"topic {topic!r} must start with '/'")
        return self._register(topic, schema)

    def add_dbc(self, path: str | Path, bus: str, *, decode: bool = False) -> None:
        """Attach a DBC file, declare its ``/decoded/<MESSAGE>`` topics, optionally decode.

        A message defined identically (same identifier and signals) in the DBCs of several
        buses, like an emergency stop sent on both, shares one topic; its records carry the
        ``bus`` field.

        Parameters
        ----------
        path : str or Path
            DBC file (loaded strictly; errors raise `DbcError` here, not in the loop).
        bus : str
            Logical bus the DBC describes.
        decode : bool
            If True the writer thread decodes every raw frame of ``bus`` it writes and logs the
            signals; otherwise the caller logs them with `log_decoded`.

        Raises
        ------
        DbcError
            The DBC does not load, or a message name is already declared with another
            identifier or other signals.
        """
        db = load_dbc(path)
        data = Path(path).read_bytes()
        bus = bus_name(bus)
        for msg in db.messages:
            shape = (msg.frame_id, tuple(sig.name for sig in msg.signals))
            known = self._decoded_shapes.get(msg.name)
            if known is not None:
                if known != shape:
                    raise DbcError(
                        f"DBC {path}: message {msg.name} (0x{msg.frame_id:X}) differs from the "
                        f"one already declared (0x{known[0]:X}, signals {', '.join(known[1])})"
                    )
                continue
            topic = decoded_topic(msg.name)
            if topic in self._topic_ids:
                raise DbcError(f"DBC {path}: topic {topic} is already registered")
            schema = decoded_message_schema(msg, source=Path(path).name)
            self._decoded_ids[msg.name] = self._register(topic, schema)
            self._decoded_shapes[msg.name] = shape
        self._queue.append((ATTACHMENT, attachment_name(bus, path), DBC_MEDIA_TYPE, data))
        if decode:
            dbs = [*self._decoder_dbs.get(bus, []), (bus, db)]
            decoder = FrameDecoder(dbs)  # raises DbcError on a duplicate identifier
            self._decoder_dbs[bus] = dbs
            self._queue.append((DECODER, bus, decoder))

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record (versions, command line, rig parameters, gains, timing mode)."""
        bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise LogFileError(f"metadata {name!r}: keys and values must be str, not {bad[0]!r}")
        self._queue.append((METADATA, name, dict(data)))

    def add_attachment(
        self, name: str, content: str | Path | bytes, media_type: str = "application/octet-stream"
    ) -> None:
        """Attach a file (read now, at setup) or bytes, e.g. the rig TOML (``text/x-toml``)."""
        if isinstance(content, bytes):
            data = content
        else:
            try:
                data = Path(content).read_bytes()
            except OSError as err:
                raise LogFileError(f"cannot attach {content}: {err.strerror}") from err
        self._queue.append((ATTACHMENT, name, media_type, data))

    def can_listener(self, bus: str) -> can.Listener:
        """A `can.Listener` logging every frame it receives as bus ``bus`` (for Notifiers)."""
        return _BusListener(self, bus)

    # ------------------------------------------------------------------ loop calls
    def _put(self, item: tuple[Any, ...]) -> None:
        if len(self._queue) >= self._max_queue or self._closed or self._failed is not None:
            self.dropped += 1
        else:
            self._queue.append(item)

    def log_frame(
        self,
        bus: str,
        t_ns: int,
        arbitration_id: int,
        data: bytes,
        *,
        rx: bool = True,
        extended: bool = False,
        fd: bool = False,
        brs: bool = False,
        esi: bool = False,
        error: bool = False,
        remote: bool = False,
        dlc: int | None = None,
        channel: str = "",
    ) -> None:
        """Log one raw frame on ``/can/<bus>/frames`` (never blocks; dropped if queue full)."""
        flags = (
            (frames.EXTENDED if extended else 0)
            | (frames.FD if fd else 0)
            | (frames.BRS if brs else 0)
            | (frames.ESI if esi else 0)
            | (frames.ERROR if error else 0)
            | (frames.REMOTE if remote else 0)
            | (0 if rx else frames.TX)
        )
        n = len(data) if dlc is None else dlc
        self._put((FRAME, bus, channel, t_ns, arbitration_id, bytes(data), flags, n))

    def log_can_message(
        self, bus: str, msg: can.Message, *, rx: bool | None = None, t_ns: int | None = None
    ) -> None:
        """Log a `can.Message` (time from ``msg.timestamp`` [s] unless ``t_ns`` is given)."""
        t = round(msg.timestamp * 1e9) if t_ns is None else t_ns
        channel = "" if msg.channel is None else str(msg.channel)
        flags = frames.flags_of(msg, rx)
        self._put((FRAME, bus, channel, t, msg.arbitration_id, bytes(msg.data), flags, msg.dlc))

    def on_message_received(self, msg: can.Message) -> None:
        """`can.Listener` hook: log ``msg`` on the bus named after its channel."""
        bus = self._bus_of_channel.get(msg.channel)
        if bus is None:
            raw = "can" if msg.channel is None else str(msg.channel)
            bus = bus_name(self._channel_names.get(raw, raw))
            self._bus_of_channel[msg.channel] = bus
        self.log_can_message(bus, msg)

    def log(self, channel: int, t_ns: int, data: Mapping[str, Any]) -> None:
        """Log a JSON message on a topic of `register_json_topic` (``t_ns`` is added)."""
        self._put((JSON, channel, t_ns, data))

    def log_decoded(
        self, message: str, t_ns: int, signals: Mapping[str, float], bus: str | None = None
    ) -> None:
        """Log decoded signals on ``/decoded/<message>`` (declared by `add_dbc`).

        ``bus`` (recommended for a message defined on several buses) becomes the record's
        ``bus`` field.
        """
        try:
            channel = self._decoded_ids[message]
        except KeyError:
            raise LogFileError(f"no decoded topic for message {message}: add_dbc first") from None
        self._put((JSON, channel, t_ns, signals if bus is None else {"bus": bus, **signals}))

    def log_event(
        self,
        t_ns: int,
        message: str,
        *,
        level: LogLevel = LogLevel.INFO,
        name: str = "hil",
        kind: str = EventKind.INFO,
    ) -> None:
        """Log an event as `foxglove.Log` on ``/events`` (``kind``: see `EventKind`)."""
        self._put((EVENT, t_ns, int(level), name, message, kind))

    # ------------------------------------------------ hil.runtime.recorder.Recorder protocol
    def frame(self, bus: str, msg: can.Message, t_ns: int, tx: bool) -> None:
        """`Recorder` hook: a frame seen (``tx=False``) or sent on ``bus`` at ``t_ns``.

        The nodes call this for every frame: `log_can_message` inlined (same item).
        """
        if len(self._queue) >= self._max_queue or self._closed or self._failed is not None:
            self.dropped += 1
            return
        try:  # bool bits in the order of hil.logs.frames' flags
            flags = (
                msg.is_extended_id
                | msg.is_fd << 1
                | msg.bitrate_switch << 2
                | msg.error_state_indicator << 3
                | msg.is_error_frame << 4
                | msg.is_remote_frame << 5
                | bool(tx) << 6
            )
        except TypeError:  # an attribute that is not a bool (e.g. None)
            flags = frames.flags_of(msg, not tx)
        channel = "" if msg.channel is None else str(msg.channel)
        data = bytes(msg.data)
        self._queue.append((FRAME, bus, channel, t_ns, msg.arbitration_id, data, flags, msg.dlc))

    def record(self, topic: str, t_ns: int, data: Mapping[str, Any]) -> None:
        """`Recorder` hook: a JSON record on ``topic``, declared on first use.

        ``/controller/state``, ``/controller/loop`` and ``/emulator/truth`` get their schemas
        from `hil.logs.schemas`; any other topic an open object schema.
        """
        channel = self._topic_ids.get(topic)
        if channel is None:
            schema = _KNOWN_SCHEMAS.get(topic, {"title": topic.strip("/"), "type": "object"})
            channel = self._register(topic, schema)
        self._put((JSON, channel, t_ns, data))

    def event(self, t_ns: int, level: str, name: str, message: str) -> None:
        """`Recorder` hook: an event; ``level`` is a `LogLevel` name, and a ``name`` that is an
        `EventKind` value (``fault``, ``check_failure``, ``state``) sets the event's kind."""
        lv = LogLevel.__members__.get(level.upper(), LogLevel.UNKNOWN)
        kind = name if name in _KINDS else EventKind.INFO
        self._put((EVENT, t_ns, int(lv), name, message, kind))

    def pump(self, *, block: bool = False) -> None:
        """``pumped`` mode: send what is queued to the writer process (no-op otherwise).

        Called from the loop's thread between cycles. Real time (``block=False``): never
        blocks; when the pipe has no room for the batch (the child fell behind), the batch
        waits for the next call and the queue absorbs the rest (dropping, and counting, at its
        bound). Lockstep (``block=True``): sends the whole queue, waiting while the pipe is
        full, so a child that falls behind slows the run down instead of losing items. Never
        raises: a child that died is reported by `close`, and what is logged meanwhile counts
        as dropped.
        """
        if not self._pumped or self._closed or self._failed is not None:
            return
        proc = self._proc
        assert proc is not None
        queue = self._queue
        unsent = 0  # items taken from the queue and not wholly in the pipe yet
        try:
            if self._pending:  # the tail of a batch the pipe had no room for last time
                unsent = self._pending_n
                if block:
                    self._write_pending(proc)
                else:
                    self._pending = self._pending[proc.write_some(self._pending) :]
                    if self._pending:
                        return  # still full: the queue absorbs (and counts drops at its bound)
                unsent = 0
            while queue:
                batch = [queue.popleft() for _ in range(min(len(queue), _PUMP_BATCH))]
                unsent = len(batch)
                try:
                    data = proc.pack(batch)
                except BaseException as stop:
                    if not isinstance(stop, Exception):  # Ctrl-C while packing: put it back
                        queue.extendleft(reversed(batch))
                        unsent = 0
                    raise
                if block:
                    self._pending, self._pending_n = data, len(batch)
                    self._write_pending(proc)
                else:
                    rest = data[proc.write_some(data) :]
                    if rest:
                        self._pending, self._pending_n = rest, len(batch)
                    unsent = 0
                    break  # one batch per real-time call
                unsent = 0
        except Exception as err:  # the child died or the pipe broke: those items are lost
            self._fail(err)
            self._pending = b""
            self.dropped += unsent

    def sync(self, timeout_s: float = SYNC_TIMEOUT_S, stop: threading.Event | None = None) -> bool:
        """Wait until the writer process has handled everything logged so far.

        A real-time loop calls it before its first cycle: the child's start (a fresh
        interpreter, its imports, the DBC decoders it compiles from the first items) takes
        about a second of CPU, and on a 2-core host two such children beside the loop cost it
        missed deadlines (docs/performance.md). True when the child answered within
        ``timeout_s``; False when it did not, when ``stop`` was set (a signal) or when it
        ended (`close` reports that). Nothing is lost either way: what is not in the pipe yet
        stays queued. Without a writer process there is nothing to wait for: True.
        """
        proc = self._proc
        if proc is None or self._closed or self._failed is not None:
            return proc is None
        deadline = time.monotonic() + timeout_s
        self._sync_token += 1
        self._queue.append((SYNC, self._sync_token))
        if self._pumped:  # into the pipe without blocking past the deadline (`pump` never does)
            while self._queue or self._pending:
                self.pump()
                if self._failed is not None:
                    return False
                if not (self._queue or self._pending):
                    break
                left = deadline - time.monotonic()
                if left <= 0 or (stop is not None and stop.is_set()):
                    return False
                select.select([], [proc.stdin_fd], [], min(left, 0.1))
        # (the forwarding thread sends it within its period; waking it would leave `_wake` set)
        return proc.wait_synced(self._sync_token, max(0.0, deadline - time.monotonic()), stop)

    def _write_pending(self, proc: WriterProcess) -> None:
        """Write `_pending` whole, waiting while the pipe is full. What is not written yet
        stays in `_pending` (an interrupt meanwhile leaves the stream whole: `close` sends
        the rest first)."""
        while self._pending:
            n = proc.write_some(self._pending)
            self._pending = self._pending[n:]
            if self._pending:
                select.select([], [proc.stdin_fd], [], None)

    # ------------------------------------------------------------------ shutdown
    def close(self) -> None:
        """Drain the queue, finish the file (summary, indexes) and close it. Idempotent.

        Raises
        ------
        LogFileError
            If writing failed in the background thread (e.g. disk full).
        """
        self._closed = True
        self._wake.set()
        if self._pumped and self._thread.ident is None:
            self._thread.start()  # forwards what is left and finishes the file
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join()
        if self._failed is not None:
            raise LogFileError(f"writing log {self.path or ''} failed: {self._failed}")

    stop = close

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ writer thread
    def _stats(self) -> dict[str, str]:
        return {
            "library": LIBRARY,
            "written": str(sum(self.written.values())),
            "dropped": str(self.dropped),
            "errors": str(self.errors),
            "max_queue": str(self._max_queue),
        }

    def _fail(self, err: BaseException) -> None:
        """Record the writer's failure and say it at once on stderr, one line: the run goes
        on (the loop must not stop for its log) but unlogged, and `close` raises it at the end.
        """
        if self._failed is None and not self._closed:
            with contextlib.suppress(Exception):  # a closed stderr: close() still reports it
                print(
                    f"warning: log {self.path or ''}: writing failed ({type(err).__name__}: "
                    f"{' '.join(str(err).split())}); the run goes on without this log",
                    file=sys.stderr,
                    flush=True,
                )
        self._failed = err

    def _forward(self, proc: WriterProcess) -> None:
        """Writer-process mode: pickle what the loop queued and pipe it to the child."""
        main = threading.main_thread()
        queue = self._queue
        reported = 0
        try:
            if self._pending:  # the tail of a pumped batch the pipe had no room for
                proc.write(self._pending)
                self._pending = b""
            while True:
                if queue:
                    batch = [queue.popleft() for _ in range(min(len(queue), _SEND_BATCH))]
                    if self.dropped > reported and len(queue) < self._max_queue // 2:
                        reported = self.dropped
                        batch.append((DROPS, reported, self._max_queue))
                    proc.send(batch)  # the GIL is released while the pipe takes it
                    if len(queue) < self._yield_below:
                        self._wake.wait(_FORWARD_PERIOD_S)  # let the loop fill the next batch
                elif self._closed or not main.is_alive():
                    break
                else:
                    self._wake.wait(_FORWARD_PERIOD_S)
            if self.dropped > reported:
                proc.send([(DROPS, self.dropped, self._max_queue)])
            stats = self._stats()
            del stats["written"], stats["errors"]  # the child counts those
            self._result = proc.finish(stats)
        except BaseException as err:  # the loop must never die silently
            self._fail(err)
            self._result = proc.wait()
        finally:
            self._closed = True
        if "failed" in self._result:
            self._failed = LogFileError(str(self._result["failed"]))

    def _run(self) -> None:
        if self._proc is not None:
            self._forward(self._proc)
            return
        w = self._sink
        assert w is not None
        main = threading.main_thread()
        last_flush = time.monotonic()
        try:
            while True:
                queue = self._queue
                if queue:
                    for _ in range(_BATCH):
                        if not queue:
                            break
                        w.handle(queue.popleft())
                    if self.dropped > w.dropped_reported and len(queue) < self._max_queue // 2:
                        w.report_drops(self.dropped, self._max_queue)
                    # hand the GIL to the control loop between batches: without this a busy
                    # writer keeps it for a whole switch interval (5 ms) at a time
                    # (sched_yield releases it; time.sleep(0) would cost the timer slack);
                    # not while a backlog builds up, or a producer faster than the writer
                    # (lockstep) would fill the queue and lose items
                    if len(queue) < self._yield_below:
                        os.sched_yield()
                elif self._closed or not main.is_alive():
                    break
                else:
                    self._wake.wait(_IDLE_WAIT_S)
                now = time.monotonic()
                if now - last_flush >= self._flush_period_s:
                    self._mcap.flush()
                    last_flush = now
            if self.dropped > w.dropped_reported:
                w.report_drops(self.dropped, self._max_queue)
            self._mcap.add_metadata(WRITER_STATS_METADATA, self._stats())
            self._mcap.finish()
            self._file.flush()
        except BaseException as err:  # the loop must never die silently
            self._failed = err
        finally:
            self._closed = True
            if self._owns_file:
                self._file.close()


_Handler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None


def install_signal_handlers(
    writer: LogWriter, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)
) -> Callable[[], None]:
    """Close ``writer`` properly on SIGINT/SIGTERM, then behave as before.

    After closing the log the previous handler runs; if it was the default, SIGINT raises
    `KeyboardInterrupt` and SIGTERM raises ``SystemExit(128 + 15)`` so ``finally`` blocks run.
    Must be called from the main thread; returns a function restoring the previous handlers.
    """
    if threading.current_thread() is not threading.main_thread():
        raise NodeError("install_signal_handlers must be called from the main thread")
    previous: dict[int, _Handler] = {s: signal.getsignal(s) for s in signals}

    def restore() -> None:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)

    def handler(signum: int, frame: FrameType | None) -> None:
        restore()
        writer.close()
        prev = previous[signum]
        if callable(prev):
            prev(signum, frame)
        elif prev == signal.SIG_IGN:
            return
        elif signum == signal.SIGINT:
            raise KeyboardInterrupt
        else:
            raise SystemExit(128 + signum)

    for s in signals:
        signal.signal(s, handler)
    return restore
