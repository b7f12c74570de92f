"""The kernel's preemption model, read from the texts the kernel gives."""

from __future__ import annotations

import pytest

from hil.runtime.kernel import Preemption, preemption_model, read_preemption

#: This sandbox's kernel: PREEMPT_DYNAMIC, booted without preempt=, built with PREEMPT_NONE
#: (its boot log: "Dynamic Preempt: none").
DYNAMIC_NONE = """CONFIG_PREEMPT_BUILD=y
CONFIG_PREEMPT_NONE=y
# CONFIG_PREEMPT_VOLUNTARY is not set
# CONFIG_PREEMPT is not set
# CONFIG_PREEMPT_LAZY is not set
CONFIG_PREEMPT_COUNT=y
CONFIG_PREEMPTION=y
CONFIG_PREEMPT_DYNAMIC=y
"""
DEBIAN_VOLUNTARY = "CONFIG_PREEMPT_VOLUNTARY=y\nCONFIG_PREEMPT_DYNAMIC=y\n"
UNAME_DYNAMIC = "#1 SMP PREEMPT_DYNAMIC @0"
CMDLINE = "console=ttyS0 quiet reboot=k panic=1"


def _model(**kw: str | None) -> Preemption:
    args: dict[str, str | None] = {
        "realtime_flag": None,
        "debugfs": None,
        "cmdline": CMDLINE,
        "version": UNAME_DYNAMIC,
        "config": DYNAMIC_NONE,
    }
    args.update(kw)
    return preemption_model(**args)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kw", "model", "source"),
    [
        ({}, "none", "PREEMPT_DYNAMIC, build default"),
        ({"cmdline": CMDLINE + " preempt=full"}, "full", "boot command line preempt=full"),
        ({"cmdline": "preempt=voluntary quiet"}, "voluntary", "preempt=voluntary"),
        ({"cmdline": CMDLINE + " preempt=bogus"}, "none", "build default"),  # the kernel ignores it
        ({"cmdline": CMDLINE + " nopreempt=full"}, "none", "build default"),
        ({"cmdline": "preempt=none quiet preempt=full"}, "full", "preempt=full"),  # the last
        # debugfs names the active one, whatever the command line said
        ({"debugfs": "none voluntary (full) lazy\n", "cmdline": "preempt=none"}, "full", "debugfs"),
        ({"debugfs": "(none) voluntary full\n"}, "none", "debugfs"),
        ({"realtime_flag": "1\n"}, "rt", "PREEMPT_RT"),
        ({"version": "#1 SMP PREEMPT_RT Debian 6.1.0-rt"}, "rt", "PREEMPT_RT"),
        (
            {"version": "#1 SMP PREEMPT_DYNAMIC Debian", "config": DEBIAN_VOLUNTARY},
            "voluntary",
            "build default",
        ),
        ({"version": "#1 SMP PREEMPT Tue Jan 1", "config": None}, "full", "uname -v"),
        (
            {"version": "#1 SMP Tue Jan 1", "config": "CONFIG_PREEMPT=y\n"},
            "full",
            "build configuration",
        ),
        ({"version": "#1 SMP Tue Jan 1", "config": None}, "unknown", "no debugfs"),
        ({"version": UNAME_DYNAMIC, "config": None}, "unknown", "no debugfs"),
    ],
)
def test_preemption_model(kw: dict[str, str | None], model: str, source: str) -> None:
    got = _model(**kw)
    assert got.model == model
    assert source in got.source, got.source
    assert got.prompt == (model in ("rt", "full", "lazy"))
    assert got.describe() == f"{model} ({got.source})"


def test_read_preemption_gives_a_known_model() -> None:
    assert read_preemption().model in ("rt", "full", "lazy", "voluntary", "none", "unknown")
