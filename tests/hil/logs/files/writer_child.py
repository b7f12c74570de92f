"""Child process for the crash-safety tests (run as a script, not collected by pytest).

``writer_child.py kill OUT``: log frame i (id 0x123, data = i as 8 little-endian bytes,
t_ns = i ms) at 1 kHz on the monotonic clock, forever; prints ``ready`` then every 50 frames
``<i> <time.monotonic()>`` (i = frames logged so far), flushed. The parent SIGKILLs it.

``writer_child.py noclose OUT``: log 300 frames and exit without closing the writer.

A third argument ``process`` gives the `LogWriter` a writer process (``process=True``).
"""

from __future__ import annotations

import sys
import time

from hil.logs.writer import LogWriter


def main() -> None:
    mode, out = sys.argv[1], sys.argv[2]
    w = LogWriter(out, process=sys.argv[3:] == ["process"])
    if mode == "noclose":
        for i in range(300):
            w.log_frame("valves", i * 1_000_000, 0x123, i.to_bytes(8, "little"))
        return
    print("ready", flush=True)
    start = time.monotonic()
    i = 0
    while True:
        due = start + i * 1e-3
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        w.log_frame("valves", i * 1_000_000, 0x123, i.to_bytes(8, "little"))
        i += 1
        if i % 50 == 0:
            print(i, time.monotonic(), flush=True)


if __name__ == "__main__":
    main()
