"""Bad input found by review, each a one-line error naming it (they were tracebacks, hangs
or allocations of tens of GB)."""

from __future__ import annotations

from pathlib import Path

import pytest

from hil.cli.main import main


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)))
    utf16 = tmp_path / "utf16.toml"
    utf16.write_text('[loop]\nrate = "500 Hz"\n', encoding="utf-16")
    delay = tmp_path / "delay.toml"
    delay.write_text("delay_compensation = 100000\n")
    long_run = tmp_path / "long.toml"
    long_run.write_text('duration = "1e300 s"\n')
    plain = tmp_path / "plain.toml"
    plain.write_text("")
    return {
        "binary": str(binary),
        "utf16": str(utf16),
        "delay": str(delay),
        "long": str(long_run),
        "plain": str(plain),
    }


CASES = [
    (["run", "--config", "{binary}"], "binary.toml: not UTF-8 text"),
    (["run", "--config", "{utf16}"], "utf16.toml: not UTF-8 text"),
    (["rig", "--rig", "{binary}"], "binary.toml: not UTF-8 text"),
    (["run", "--scenario", "{binary}"], "binary.toml: not UTF-8 text"),
    (["run", "--config", "{delay}", "--bus", "virtual"], "delay_compensation: must be 0..10"),
    (["design", "--delay", "100000"], "--delay: must be 0..10 samples"),
    (["simulate", "--delay", "100000"], "--delay: must be 0..10 samples"),
    (["simulate", "--duration", "1e7"], "--duration: must be > 0 and <= 86400 s"),
    (["run", "--duration", "1e300", "--bus", "virtual"], "--duration: must be a time > 0"),
    (["run", "--scenario", "{long}", "--bus", "virtual"], "long.toml.duration: must be a time"),
    (["doctor", "--config", "{plain}", "--listen", "inf"], "--listen: must be > 0 and <= 3600"),
]


@pytest.mark.parametrize(("argv", "says"), CASES)
def test_one_line_error(
    files: dict[str, str],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    says: str,
) -> None:
    args = [a.format(**files) for a in argv]
    if args[0] in ("run", "simulate"):
        args += ["--out", str(tmp_path / "out")]
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and says in err[-1], err
    assert not any("Traceback" in line for line in err)


@pytest.mark.parametrize("cmd", ["run", "controller", "emulator"])
def test_an_unwritable_log_folder_names_the_option(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], cmd: str
) -> None:
    """The nodes' `--out` (log.dir): `controller`/`emulator` said only `[Errno 2] ...`."""
    bad = "/proc/hil-test-unwritable/logs"  # procfs takes no new entries, root included
    assert main([cmd, "--bus", "virtual", "--duration", "0.1", "--out", bad]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: --out (log.dir): cannot write {bad} (No such file or directory)"]
    (tmp_path / "f").write_text("")
    assert main([cmd, "--bus", "virtual", "--duration", "0.1", "--out", str(tmp_path / "f")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: --out (log.dir): {tmp_path / 'f'} is a file, not a folder"]


def test_a_closed_pipe_is_no_error(tmp_path: Path) -> None:
    """`hil log decode X | head -1` printed `error: [Errno 32] Broken pipe`, exit 1: now
    quiet, exit 141 (128 + SIGPIPE) as a shell reports for other tools."""
    import subprocess
    import sys

    out = tmp_path / "run"
    assert main(["run", "--duration", "0.2", "--out", str(out)]) == 0
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil.cli.main", "log", "decode", str(out / "controller.mcap")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    assert proc.stdout.readline().startswith(b"{")
    proc.stdout.close()  # the reader has all it wanted
    err = proc.stderr.read().decode()
    assert proc.wait(60) == 141 and err == "", err
