"""The log writer in its own process: queue items cross a pipe as pickled batches.

All threads of a node share one GIL, so a writer thread's serialisation (JSON, decoding,
MCAP records, ~5 us per frame) is taken from the control loop. With
``LogWriter(path, process=True)`` the writer thread only forwards: it pickles what the loop
queued (~0.2 us per item) and writes it to this module's child process (``python -m
hil.logs.logproc FD CHUNK_SIZE FLUSH_PERIOD_S EVENTS_ID``), which runs the same `hil.logs.sink.Sink`
into the file on another core.

Protocol on the child's stdin: batches ``<u32 little-endian length><pickle of a list of queue
items>``; besides the `hil.logs.sink` items, ``(DROPS, total, bound)`` asks for a ``drop``
event, ``(BAD, item, why)`` stands for an item that did not pickle (counted as an error) and
``(FINISH, stats)`` ends the file (the writer-stats metadata, then the summary), and
``(SYNC, token)`` asks the child to say ``{"synced": token}`` on stdout once it has handled
everything before it (`WriterProcess.wait_synced`: a real-time loop starts only when its
writers have imported their modules and compiled their decoders, which would otherwise take
the CPU of its first second).
At end of input without ``FINISH`` (the parent was killed) the child finishes the file with
what it received. Its last stdout line is JSON: ``{"written": {topic: n}, "errors": n}`` or
``{"failed": "<one line>"}``. The child ignores SIGINT and SIGTERM: the parent's handlers
close the log, and a parent that dies closes the pipe.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Mapping
from typing import IO, Any, Final

from hil.errors import LogFileError

DROPS: Final = 100  # (DROPS, total dropped, queue bound)
FINISH: Final = 101  # (FINISH, writer-stats metadata dict)
BAD: Final = 102  # (BAD, the item with what does not pickle as None, why)
SYNC: Final = 103  # (SYNC, token): the child answers {"synced": token} on stdout

_LENGTH: Final = struct.Struct("<I")
_PIPE_SIZE: Final = 1 << 20  # ask for a 1 MiB pipe (Linux F_SETPIPE_SZ): bursts do not block
_POLL_S: Final = 0.1  # waits for the child check their stop event this often


class WriterProcess:
    """Parent's handle on the child writing one log.

    Parameters
    ----------
    fd : int
        Open, writable file descriptor of the log file (inherited by the child; the caller
        closes its own copy).
    chunk_size : int
        Uncompressed chunk size [bytes].
    flush_period_s : float
        Longest time between two flushes of the child [s].
    events_id : int
        The writer's id of its ``/events`` topic.
    """

    def __init__(self, fd: int, chunk_size: int, flush_period_s: float, events_id: int) -> None:
        cmd = [sys.executable, "-m", "hil.logs.logproc", str(fd), str(chunk_size)]
        try:
            self._proc = subprocess.Popen(
                [*cmd, repr(flush_period_s), str(events_id)],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                pass_fds=(fd,),
                close_fds=True,
            )
        except OSError as err:
            raise LogFileError(f"cannot start the log writer process: {err.strerror}") from err
        assert self._proc.stdin is not None
        self._stdin: IO[bytes] = self._proc.stdin
        fd = self._stdin.fileno()
        with contextlib.suppress(OSError):  # the default size works, bursts block sooner
            fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), _PIPE_SIZE)
        os.set_blocking(fd, False)  # `write_some` must never wait; `write` waits with select
        self._fd = fd
        self._stdout_head = b""  # what `wait_synced` read of the child's stdout, for `wait`

    @property
    def pid(self) -> int:
        """The child's process id (a real-time parent keeps it off its CPUs)."""
        return self._proc.pid

    @staticmethod
    def pack(items: list[tuple[Any, ...]]) -> bytes:
        """One batch as it crosses the pipe (length prefix and pickle).

        An item that does not pickle is replaced by ``(BAD, item with the culprits None,
        why)``, which the child counts as an error, as it would an item it cannot write.
        """
        try:
            data = pickle.dumps(items, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:
            data = pickle.dumps([_picklable(it) for it in items], protocol=pickle.HIGHEST_PROTOCOL)
        return _LENGTH.pack(len(data)) + data

    def send(self, items: list[tuple[Any, ...]]) -> None:
        """Send one batch (blocks while the pipe is full; raises OSError if the child died)."""
        self.write(self.pack(items))

    def write(self, data: bytes) -> None:
        """Write all of ``data``, waiting while the pipe is full (OSError if the child died)."""
        view = memoryview(data)
        while view:
            n = self.write_some(view)
            if n == 0:
                select.select([], [self._fd], [], None)
            view = view[n:]

    def write_some(self, data: bytes | memoryview) -> int:
        """Write what the pipe takes now, never waiting; returns the bytes written (maybe 0).

        The caller writes the rest before anything else, so batches stay whole in the stream.
        """
        try:
            return os.write(self._fd, data)
        except BlockingIOError:
            return 0

    @property
    def stdin_fd(self) -> int:
        """The pipe to the child (non-blocking), e.g. to wait until it takes more."""
        return self._fd

    def wait_synced(
        self, token: int, timeout_s: float, stop: threading.Event | None = None
    ) -> bool:
        """Wait for the child's ``{"synced": token}`` (the caller sent ``(SYNC, token)``).

        False when ``timeout_s`` passed first, ``stop`` was set or the child ended; the
        lines read are kept for `wait`, which reads the child's result line after them.
        """
        assert self._proc.stdout is not None
        fd = self._proc.stdout.fileno()  # read raw, before `wait` ever uses the buffered file
        want = json.dumps({"synced": token}).encode()
        deadline = time.monotonic() + timeout_s
        seen = 0  # of _stdout_head, bytes already looked at
        while True:
            end = self._stdout_head.find(b"\n", seen)
            while end >= 0:
                if self._stdout_head[seen:end].strip() == want:
                    return True
                seen = end + 1
                end = self._stdout_head.find(b"\n", seen)
            left = deadline - time.monotonic()
            if left <= 0 or (stop is not None and stop.is_set()):
                return False
            ready, _, _ = select.select([fd], [], [], min(left, _POLL_S))
            if not ready:
                continue
            chunk = os.read(fd, 4096)
            if not chunk:  # the child ended
                return False
            self._stdout_head += chunk

    def finish(self, stats: Mapping[str, str]) -> dict[str, Any]:
        """Send ``FINISH``, wait for the child and return its result line."""
        with contextlib.suppress(OSError):  # it died: its result (if any) says why
            self.send([(FINISH, dict(stats))])
        return self.wait()

    def wait(self) -> dict[str, Any]:
        """Close the pipe, wait for the child, return its JSON result (``failed`` on trouble)."""
        with contextlib.suppress(OSError):
            self._stdin.close()
        assert self._proc.stdout is not None
        # until the child exits (its last line: the result)
        out = self._stdout_head + self._proc.stdout.read()
        self._proc.stdout.close()
        self._proc.wait()
        result: dict[str, Any] = {}
        # the last line that is a result ({"synced": ...} answers come before it; a child
        # killed after one leaves no result: "exited with status N" below)
        for line in reversed(out.decode("utf-8", "replace").strip().splitlines()):
            try:
                parsed = json.loads(line)
            except ValueError:
                continue
            if isinstance(parsed, dict) and ("written" in parsed or "failed" in parsed):
                result = parsed
            break
        if not result:
            result = {"failed": f"log writer process exited with status {self._proc.returncode}"}
        return result


def _picklable(item: tuple[Any, ...]) -> tuple[Any, ...]:
    try:
        pickle.dumps(item)
    except Exception as err:
        why = f"{type(err).__name__}: {err}"
        return (BAD, tuple(_or_none(x) for x in item), why)
    return item


def _or_none(value: Any) -> Any:
    try:
        pickle.dumps(value)
    except Exception:
        return None
    return value


def _read_exact(fd: int, n: int) -> bytes | None:
    """``n`` bytes from ``fd``, or None at end of input."""
    parts = []
    while n:
        chunk = os.read(fd, min(n, 1 << 20))
        if not chunk:
            return None
        parts.append(chunk)
        n -= len(chunk)
    return b"".join(parts)


def serve(
    fd_in: int, out: IO[bytes], chunk_size: int, flush_period_s: float, events_id: int
) -> dict[str, Any]:
    """Write the log from batches on ``fd_in`` until ``FINISH`` or end of input.

    Returns
    -------
    dict
        ``{"written": {topic: n}, "errors": n}``.
    """
    from hil.logs.chunks import ChunkedWriter
    from hil.logs.schemas import DECODED_PREFIX, PROFILE, WRITER_STATS_METADATA
    from hil.logs.sink import REGISTER, Sink
    from hil.logs.writer import LIBRARY

    mcap = ChunkedWriter(out, chunk_size=chunk_size)
    mcap.start(profile=PROFILE, library=LIBRARY)
    decoded_ids: dict[str, int] = {}  # what LogWriter.add_dbc keeps, from the REGISTER items
    sink = Sink(mcap, events_id, decoded_ids)
    stats: dict[str, str] | None = None
    last_flush = time.monotonic()
    while stats is None:
        wait_s = max(0.0, flush_period_s - (time.monotonic() - last_flush))
        ready, _, _ = select.select([fd_in], [], [], wait_s)
        if ready:
            head = _read_exact(fd_in, _LENGTH.size)
            body = None if head is None else _read_exact(fd_in, _LENGTH.unpack(head)[0])
            if body is None:
                break  # the parent is gone: finish with what arrived
            items = pickle.loads(body)
            i, n = 0, len(items)
            while i < n:
                i = sink.handle_many(items, i)  # the frames and JSON records up to the next
                if i == n:  # item of another tag
                    break
                item = items[i]
                i += 1
                tag = item[0]
                if tag == FINISH:
                    stats = item[1]
                elif tag == DROPS:
                    sink.report_drops(item[1], item[2])
                elif tag == BAD:
                    sink.failed(item[1], item[2])
                elif tag == SYNC:
                    print(json.dumps({"synced": item[1]}), flush=True)
                else:
                    if tag == REGISTER and item[2].startswith(DECODED_PREFIX):
                        decoded_ids[item[2][len(DECODED_PREFIX) :]] = item[1]
                    sink.handle(item)
        if time.monotonic() - last_flush >= flush_period_s:
            mcap.flush()
            last_flush = time.monotonic()
    written = sink.written
    final = dict(stats or {"dropped": "unknown (the writer's parent ended without closing)"})
    final["written"] = str(sum(written.values()))
    final["errors"] = str(sink.errors)
    mcap.add_metadata(WRITER_STATS_METADATA, final)
    mcap.finish()
    out.flush()
    return {"written": written, "errors": sink.errors}


def _background() -> None:
    """Normal scheduling, not a real-time parent's SCHED_FIFO: the loop preempts the writer.

    (Not niced as well: on a loaded machine a niced writer fell seconds behind the loop.)
    """
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def main(argv: list[str]) -> int:
    """Child entry point: ``FD CHUNK_SIZE FLUSH_PERIOD_S EVENTS_ID``; prints the JSON result."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _background()
    try:
        fd, chunk_size, events_id = int(argv[0]), int(argv[1]), int(argv[3])
        flush_s = float(argv[2])
        with os.fdopen(fd, "wb") as out:
            result = serve(sys.stdin.fileno(), out, chunk_size, flush_s, events_id)
    except BaseException as err:  # reported to the parent, which raises LogFileError
        detail = " ".join(str(err).split()) or type(err).__name__
        _answer({"failed": f"{type(err).__name__}: {detail}"})
        return 1
    _answer(result)
    return 0


def _answer(result: dict[str, str]) -> None:
    """The result line for the parent; a parent already gone (killed) cannot read it, and
    the file is finished anyway: nothing to say then, least of all a traceback."""
    with contextlib.suppress(BrokenPipeError, OSError):
        print(json.dumps(result), flush=True)
    with contextlib.suppress(BrokenPipeError, OSError):
        sys.stdout.close()  # the interpreter's own flush at exit must not raise either


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
