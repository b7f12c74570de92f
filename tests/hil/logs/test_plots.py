"""plot: the figure set of the sample log (PNG files, non-empty)."""

from __future__ import annotations

from pathlib import Path

import pytest

from hil.errors import LogFileError
from hil.logs.plots import plot_log
from hil.logs.reader import open_log
from hil.logs.writer import LogWriter

from .conftest import Sample


@pytest.mark.slow  # 11 figures: 2-5 s on the shared machine
def test_figures_of_the_sample(sample: Sample, tmp_path: Path) -> None:
    with open_log(sample.path) as log:
        paths = plot_log(log, tmp_path)
    names = sorted(p.name for p in paths)
    assert names == sorted(
        [f"tracking_leg{i}.png" for i in range(1, 5)]
        + [f"error_leg{i}.png" for i in range(1, 5)]
        + ["spool.png", "loop_timing.png", "pressures.png"]
    )
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


def test_nothing_to_plot(tmp_path: Path) -> None:
    path = tmp_path / "empty.mcap"
    with LogWriter(path):
        pass
    with open_log(path) as log, pytest.raises(LogFileError, match="nothing to plot"):
        plot_log(log, tmp_path / "out")


def test_an_emulator_log_gets_its_spool_figure(tmp_path: Path) -> None:
    """logs.md promised the emulator's x_v in spool.png; only pressures.png came."""
    path = tmp_path / "emulator.mcap"
    with LogWriter(path) as w:
        for k in range(50):
            x = [[1e6 + k, 2e6, 1e-4 * k], [1e6, 2e6, -1e-4 * k]]  # (p1, p2, xv) of two legs
            w.record(
                "/emulator/truth",
                k * 2_000_000,
                {"p1": [r[0] for r in x], "p2": [r[1] for r in x], "xv": [r[2] for r in x]},
            )
    with open_log(path) as log:
        names = sorted(p.name for p in plot_log(log, tmp_path / "out"))
    assert names == ["pressures.png", "spool.png"]
