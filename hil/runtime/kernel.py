"""The Linux kernel's preemption model: how soon a woken SCHED_FIFO loop gets its CPU.

A real-time priority only orders runnable tasks. Whether the kernel may take the CPU from a
task that is inside a system call (a write, a page fault, a fork) is the kernel's preemption
model:

- ``rt`` (PREEMPT_RT): almost everything is preemptible, latencies of tens of us;
- ``full`` (PREEMPT): kernel code is preempted at once, outside short critical sections;
- ``lazy`` (PREEMPT_LAZY, Linux 6.13+): as full for real-time tasks;
- ``voluntary``: preempted only at the kernel's explicit rescheduling points;
- ``none``: only on return to user space, or where kernel code yields. A woken loop waits
  while the other CPUs run another task's kernel work, for milliseconds on a busy host.

A ``PREEMPT_DYNAMIC`` kernel picks one of none/voluntary/full/lazy at boot (``preempt=`` on
the command line, else the build's default) and says which in its boot log (``Dynamic
Preempt: none``) and in debugfs (``/sys/kernel/debug/sched/preempt``, the active one in
parentheses). `preemption_model` reads those texts; `read_preemption` gathers them.
"""

from __future__ import annotations

import contextlib
import gzip
import os
import re
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Final

#: Models under which a SCHED_FIFO loop gets its CPU promptly (others: docs/deploy.md).
PROMPT: Final = frozenset({"rt", "full", "lazy"})

_DYNAMIC: Final = ("none", "voluntary", "full", "lazy")
_CONFIG_DEFAULT: Final = (
    ("CONFIG_PREEMPT_RT=y", "rt"),
    ("CONFIG_PREEMPT_LAZY=y", "lazy"),
    ("CONFIG_PREEMPT=y", "full"),
    ("CONFIG_PREEMPT_VOLUNTARY=y", "voluntary"),
    ("CONFIG_PREEMPT_NONE=y", "none"),
)


@dataclass(frozen=True)
class Preemption:
    """The kernel's preemption model and where it was read."""

    model: str  # rt, full, lazy, voluntary, none, or unknown
    source: str  # e.g. "debugfs", "boot command line preempt=full", "build default"

    @property
    def prompt(self) -> bool:
        """A woken SCHED_FIFO task gets its CPU promptly (rt, full, lazy)."""
        return self.model in PROMPT

    def describe(self) -> str:
        """``none (PREEMPT_DYNAMIC, build default)``."""
        return f"{self.model} ({self.source})"


def preemption_model(
    *,
    realtime_flag: str | None,
    debugfs: str | None,
    cmdline: str,
    version: str,
    config: str | None,
) -> Preemption:
    """The preemption model from the kernel's own texts (pure: nothing is read here).

    Parameters
    ----------
    realtime_flag : str or None
        ``/sys/kernel/realtime`` (``1`` on PREEMPT_RT), None if absent.
    debugfs : str or None
        ``/sys/kernel/debug/sched/preempt`` (``none (voluntary) full``), None if unreadable.
    cmdline : str
        ``/proc/cmdline``.
    version : str
        ``uname -v`` (``#1 SMP PREEMPT_DYNAMIC ...``).
    config : str or None
        The build configuration (``/proc/config.gz`` or ``/boot/config-<release>``), None if
        neither is there.
    """
    words = version.split()
    if (realtime_flag or "").strip() == "1" or "PREEMPT_RT" in words:
        return Preemption("rt", "PREEMPT_RT kernel")
    if debugfs is not None:
        active = re.search(r"\((\w+)\)", debugfs)
        if active is not None:
            return Preemption(active.group(1), "debugfs sched/preempt")
    dynamic = "PREEMPT_DYNAMIC" in words or (
        config is not None and "CONFIG_PREEMPT_DYNAMIC=y" in config
    )
    if dynamic:
        chosen = re.findall(r"(?:^|\s)preempt=(\w+)", cmdline)  # the kernel: the last wins
        if chosen and chosen[-1] in _DYNAMIC:
            return Preemption(
                chosen[-1], f"PREEMPT_DYNAMIC, boot command line preempt={chosen[-1]}"
            )
    if config is not None:
        lines = set(config.splitlines())
        for line, model in _CONFIG_DEFAULT:
            if line in lines:
                how = "PREEMPT_DYNAMIC, build default" if dynamic else "build configuration"
                return Preemption(model, how)
    if "PREEMPT" in words and not dynamic:
        return Preemption("full", "uname -v says PREEMPT")
    return Preemption("unknown", "no debugfs, build configuration or preempt= to read")


def _read(path: str | Path) -> str | None:
    with contextlib.suppress(OSError, UnicodeDecodeError):
        return Path(path).read_text()
    return None


def _config(release: str) -> str | None:
    with contextlib.suppress(OSError, EOFError, UnicodeDecodeError, zlib.error):
        return gzip.decompress(Path("/proc/config.gz").read_bytes()).decode()
    return _read(f"/boot/config-{release}")


def read_preemption() -> Preemption:
    """The running kernel's preemption model (`preemption_model` of its files)."""
    uname = os.uname()
    return preemption_model(
        realtime_flag=_read("/sys/kernel/realtime"),
        debugfs=_read("/sys/kernel/debug/sched/preempt"),
        cmdline=_read("/proc/cmdline") or "",
        version=uname.version,
        config=_config(uname.release),
    )
