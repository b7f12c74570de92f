"""A fingerprint of an MCAP log, topic by topic: message count and sha256 of (log time, data).

Usage::

    .venv/bin/python benchmarks/log_digest.py LOG.mcap [LOG2.mcap]

With one log: one line per topic (``/can/...``, ``/decoded/...``, ``/emulator/...``,
``/controller/...``). With two: the topics whose count or digest differ, and exit 1 if any.
docs/performance.md compares the paper run's logs of two versions of the code this way
(``bench_scenario.py --duration 6 --out DIR`` from each), to show a change left the run's
frames and records as they were, or which topics it changed. Metadata, attachments and the
``/events`` topic (which carries the run's wall-clock times) are left out.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from collections import Counter

from mcap.reader import make_reader

TOPICS = ("/can", "/decoded", "/emulator", "/controller")


def digest(path: str) -> dict[str, tuple[int, str]]:
    """``{topic: (messages, sha256 hex)}`` of the log at ``path``."""
    hashes: dict[str, hashlib._Hash] = {}
    counts: Counter[str] = Counter()
    with open(path, "rb") as f:
        for _schema, channel, msg in make_reader(f).iter_messages(log_time_order=False):
            if not channel.topic.startswith(TOPICS):
                continue
            h = hashes.setdefault(channel.topic, hashlib.sha256())
            h.update(msg.log_time.to_bytes(8, "little") + msg.data)
            counts[channel.topic] += 1
    return {t: (counts[t], hashes[t].hexdigest()) for t in sorted(hashes)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("logs", nargs="+", metavar="LOG", help="one or two MCAP logs")
    args = parser.parse_args(argv)
    if len(args.logs) > 2:
        parser.error("give one or two logs")
    digests = [digest(p) for p in args.logs]
    if len(digests) == 1:
        for topic, (n, h) in digests[0].items():
            print(f"{topic} {n} {h[:16]}")
        return 0
    a, b = digests
    differ = [t for t in sorted(set(a) | set(b)) if a.get(t) != b.get(t)]
    for t in differ:
        print(f"differs: {t} ({a.get(t, (0, ''))[0]} / {b.get(t, (0, ''))[0]} messages)")
    print(f"{len(a) + len(set(b) - set(a)) - len(differ)} topics identical, {len(differ)} differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
