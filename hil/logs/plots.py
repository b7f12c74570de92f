"""``hil log plot``: PNG figures of one log (matplotlib, Agg backend).

Per leg, tracking (y_ref and y against t, like the paper's Fig. 7) and tracking error (Fig. 8)
from ``/controller/state``; spool commands u (and the emulator's true x_v), chamber pressures
p1/p2 from ``/emulator/truth`` and a histogram of the control-loop period. `plot_tracking` and
`plot_error` of `hil.plots` are used when that module exists; the fallbacks here draw the same.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hil.errors import LogFileError
from hil.logs.reader import LogFile, with_progress
from hil.logs.schemas import CONTROLLER_STATE_TOPIC, EMULATOR_TRUTH_TOPIC

_Plot = Callable[..., Any]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_tracking(
    t: NDArray[np.float64],
    y_ref: NDArray[np.float64],
    y: NDArray[np.float64],
    path: str | Path,
    title: str,
) -> None:
    """Reference and measured rod displacement [m] against time [s] (paper Fig. 7)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
    ax.plot(t, y_ref, "--", label="y_ref")
    ax.plot(t, y, label="y")
    ax.set(xlabel="t [s]", ylabel="displacement [m]", title=title)
    ax.grid(True)
    ax.legend()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_error(
    t: NDArray[np.float64], e: NDArray[np.float64], path: str | Path, title: str
) -> None:
    """Tracking error e = y_ref - y [m] against time [s] (paper Fig. 8)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
    ax.plot(t, e)
    ax.set(xlabel="t [s]", ylabel="error [m]", title=title)
    ax.grid(True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _tracking_functions() -> tuple[_Plot, _Plot]:
    """`hil.plots`' functions if that module provides them, else the ones above."""
    try:
        mod = importlib.import_module("hil.plots")
    except ImportError:
        return plot_tracking, plot_error
    return getattr(mod, "plot_tracking", plot_tracking), getattr(mod, "plot_error", plot_error)


def _columns(
    log: LogFile, topic: str, fields: tuple[str, ...], tick: Callable[[int], None] | None
) -> dict[str, NDArray[np.float64]]:
    t: list[int] = []
    cols: dict[str, list[Any]] = {f: [] for f in fields}
    for _topic, t_ns, rec in with_progress(log.messages([topic], log_time_order=False), tick):
        t.append(t_ns)
        for f in fields:
            cols[f].append(rec.get(f))
    out = {"t_ns": np.asarray(t, dtype=np.float64)}
    for f, values in cols.items():
        if values and all(v is not None for v in values):
            try:
                out[f] = np.asarray(values, dtype=np.float64)
            except (TypeError, ValueError) as err:
                raise LogFileError(f"{log.path}: {topic} field {f} is not numeric: {err}") from err
    return out


def _per_leg_figure(
    series: list[tuple[str, NDArray[np.float64], NDArray[np.float64], float]],
    ylabel: str,
    title: str,
    path: Path,
) -> None:
    """One subplot per leg; each series is (label, t [s], data [n, legs], scale)."""
    plt = _pyplot()
    n_legs = max(s[2].shape[1] for s in series)
    fig, axes = plt.subplots(
        n_legs, 1, figsize=(7, 2.0 * n_legs + 0.5), sharex=True, squeeze=False, layout="constrained"
    )
    for leg in range(n_legs):
        ax = axes[leg, 0]
        for label, t, data, scale in series:
            if leg < data.shape[1]:
                ax.plot(t, data[:, leg] * scale, label=label)
        ax.set_ylabel(f"leg {leg + 1}\n{ylabel}")
        ax.grid(True)
    axes[0, 0].legend(loc="upper right")
    axes[0, 0].set_title(title)
    axes[-1, 0].set_xlabel("t [s]")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_log(
    log: LogFile, out_dir: str | Path, *, tick: Callable[[int], None] | None = None
) -> list[Path]:
    """Write the figures of ``log`` into ``out_dir``; returns the files written.

    Raises
    ------
    LogFileError
        Neither ``/controller/state`` nor ``/emulator/truth`` is in the log.
    """
    topics = {t.topic for t in log.topics()}
    if CONTROLLER_STATE_TOPIC not in topics and EMULATOR_TRUTH_TOPIC not in topics:
        raise LogFileError(f"{log.path}: nothing to plot (no /controller/state, /emulator/truth)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    t0 = log.start_ns
    truth: dict[str, NDArray[np.float64]] = {}
    if EMULATOR_TRUTH_TOPIC in topics:
        truth = _columns(log, EMULATOR_TRUTH_TOPIC, ("p1", "p2", "xv"), tick)
    if CONTROLLER_STATE_TOPIC in topics:
        c = _columns(log, CONTROLLER_STATE_TOPIC, ("t", "y_ref", "y", "e", "u"), tick)
        t = c.get("t", (c["t_ns"] - t0) / 1e9)
        tracking, error = _tracking_functions()
        if "y_ref" in c and "y" in c:
            e = c.get("e", c["y_ref"] - c["y"])
            for leg in range(c["y"].shape[1] if c["y"].ndim == 2 else 0):
                p = out / f"tracking_leg{leg + 1}.png"
                tracking(t, c["y_ref"][:, leg], c["y"][:, leg], p, f"Leg {leg + 1}: tracking")
                written.append(p)
                p = out / f"error_leg{leg + 1}.png"
                error(t, e[:, leg], p, f"Leg {leg + 1}: tracking error")
                written.append(p)
        t_log = (c["t_ns"] - t0) / 1e9
        if "u" in c and c["u"].ndim == 2:
            series = [("u (command)", t_log, c["u"], 1e3)]
            if "xv" in truth and truth["xv"].ndim == 2:
                series.append(("x_v (emulator)", (truth["t_ns"] - t0) / 1e9, truth["xv"], 1e3))
            p = out / "spool.png"
            _per_leg_figure(series, "spool [mm]", "Spool commands (log time)", p)
            written.append(p)
        if len(c["t_ns"]) > 2:
            p = out / "loop_timing.png"
            _histogram(np.diff(c["t_ns"]) / 1e6, p)
            written.append(p)
    elif "xv" in truth and truth["xv"].ndim == 2:  # an emulator's log: its spools alone
        series = [("x_v (emulator)", (truth["t_ns"] - t0) / 1e9, truth["xv"], 1e3)]
        p = out / "spool.png"
        _per_leg_figure(series, "spool [mm]", "Spool positions (emulator, log time)", p)
        written.append(p)
    written += _platform_figures(log, topics, out, t0, tick)
    if "p1" in truth and "p2" in truth and truth["p1"].ndim == 2:
        tt = (truth["t_ns"] - t0) / 1e9
        p = out / "pressures.png"
        pressures = [("p1", tt, truth["p1"], 1e-6), ("p2", tt, truth["p2"], 1e-6)]
        _per_leg_figure(pressures, "p [MPa]", "Chamber pressures (emulator, log time)", p)
        written.append(p)
    return written


def _filled(
    log: LogFile, topic: str, field: str, tick: Callable[[int], None] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """``(t_ns, values)`` of a field present in some records (NaN where missing), or None."""
    t, rows, width = [], [], 0
    for _topic, t_ns, rec in with_progress(log.messages([topic], log_time_order=False), tick):
        v = rec.get(field)
        t.append(t_ns)
        rows.append(v)
        if v is not None:
            width = len(v) if isinstance(v, list) else 1
    if not width:
        return None
    data = np.full((len(rows), width), np.nan)
    for i, v in enumerate(rows):
        if v is not None:
            data[i] = v
    return np.asarray(t, dtype=np.float64), data


def _platform_figures(
    log: LogFile, topics: set[str], out: Path, t0: int, tick: Callable[[int], None] | None
) -> list[Path]:
    """Orientation tracking (deg, FK of the measured legs) and the internal leg force (N)."""
    plt = _pyplot()
    written: list[Path] = []
    if CONTROLLER_STATE_TOPIC in topics:
        ref = _filled(log, CONTROLLER_STATE_TOPIC, "rpy_ref_deg", tick)
        fk = _filled(log, CONTROLLER_STATE_TOPIC, "rpy_deg", tick)
        if ref is not None and fk is not None:
            t = (ref[0] - t0) / 1e9
            fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True, layout="constrained")
            for k, axis in enumerate(("roll", "pitch", "yaw")):
                axes[k, 0].plot(t, ref[1][:, k], "--", label="reference")
                axes[k, 0].plot(t, fk[1][:, k], label="FK of measured legs")
                axes[k, 0].set_ylabel(f"{axis} [deg]")
                axes[k, 1].plot(t, ref[1][:, k] - fk[1][:, k])
                axes[k, 1].set_ylabel(f"{axis} error [deg]")
                for ax in axes[k]:
                    ax.grid(True)
            axes[0, 0].legend(loc="upper right")
            axes[0, 0].set_title("Orientation tracking")
            axes[0, 1].set_title("Orientation error (reference - FK)")
            axes[-1, 0].set_xlabel("t [s] (log time)")
            axes[-1, 1].set_xlabel("t [s] (log time)")
            p = out / "orientation.png"
            fig.savefig(p, dpi=100)
            plt.close(fig)
            written.append(p)
    if EMULATOR_TRUTH_TOPIC in topics:
        f_int = _filled(log, EMULATOR_TRUTH_TOPIC, "internal_force", tick)
        if f_int is not None:
            fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
            ax.plot((f_int[0] - t0) / 1e9, f_int[1][:, 0] * 1e-3)
            ax.set(
                xlabel="t [s] (log time)",
                ylabel="internal force [kN]",
                title="Internal (force-fighting) leg force n . F (emulator)",
            )
            ax.grid(True)
            p = out / "internal_force.png"
            fig.savefig(p, dpi=100)
            plt.close(fig)
            written.append(p)
    return written


def _histogram(period_ms: NDArray[np.float64], path: Path) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
    ax.hist(period_ms, bins=100, log=True)
    ax.set(
        xlabel="scheduled control period [ms] (the cycles' t; a gap: skipped deadlines)",
        ylabel="count",
        title=f"Control periods on the schedule: mean {period_ms.mean():.4g} ms, "
        f"max {period_ms.max():.4g} ms",
    )
    ax.grid(True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
