"""Output paths of ``hil log``: no command overwrites an MCAP log; a missing folder is named."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from hil.cli.main import main
from hil.errors import LogFileError
from hil.logs.chunks import MAGIC
from hil.logs.outputs import check_output_dir, check_output_file, is_mcap_log, writable_dir

from .conftest import Sample


def _one_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def test_is_mcap_log(sample: Sample, tmp_path: Path) -> None:
    cut = tmp_path / "cut.png"  # a truncated log is still a log, whatever its name
    cut.write_bytes(sample.path.read_bytes()[:100])
    old = tmp_path / "old.asc"
    old.write_text("date Mon Dec 14 10:00:00 2026\n")
    assert is_mcap_log(sample.path) and is_mcap_log(cut)
    assert not is_mcap_log(old) and not is_mcap_log(tmp_path) and not is_mcap_log(tmp_path / "n")
    (tmp_path / "short").write_bytes(MAGIC[:4])
    assert not is_mcap_log(tmp_path / "short")


def test_library_checks(sample: Sample, tmp_path: Path) -> None:
    check_output_file(tmp_path / "new.asc", "--asc")  # missing file in an existing folder
    (tmp_path / "f").write_text("x")
    cases: list[tuple[str | Path, str]] = [
        (sample.path, f"--asc: {sample.path} is an MCAP log; refusing to overwrite it"),
        (tmp_path / "no" / "x.asc", f"--asc: folder {tmp_path / 'no'} does not exist"),
        (tmp_path / "f" / "x.asc", f"--asc: {tmp_path / 'f'} is not a folder"),
        (tmp_path, f"--asc: {tmp_path} is a folder; give a file name"),
        ("", "--asc: empty path"),
    ]
    for path, says in cases:
        with pytest.raises(LogFileError) as e:
            check_output_file(path, "--asc")
        assert str(e.value) == says
    check_output_dir(tmp_path / "a" / "b", "--csv", "*.csv")  # created later, with parents
    shutil.copy(sample.path, tmp_path / "x.csv")
    check_output_dir(tmp_path, "--out", "*.png")  # an MCAP named .csv is not a plot's target
    for path, says in [
        (tmp_path, f"--csv: {tmp_path / 'x.csv'} is an MCAP log; refusing to overwrite it"),
        (tmp_path / "f", f"--csv: {tmp_path / 'f'} is a file, not a folder"),
        (tmp_path / "f" / "d", f"--csv: {tmp_path / 'f'} is a file, not a folder"),
    ]:
        with pytest.raises(LogFileError) as e:
            check_output_dir(path, "--csv", "*.csv")
        assert str(e.value) == says


#: (argv, the option in the message, the target) of every command that writes a file;
#: {other} is another run's log, {dir} a folder holding it as {dir}/<name>.
WRITERS = [
    (["export", "{log}", "--asc", "{other}"], "--asc", "{other}"),
    (["export", "{log}", "--blf", "{other}"], "--blf", "{other}"),
    (["export", "{log}", "--candump", "{other}"], "--candump", "{other}"),
    (["decode", "{log}", "--out", "{other}"], "--out", "{other}"),
    (["recover", "{log}", "{other}"], "OUT", "{other}"),
    (["export", "{log}", "--csv", "{dir}"], "--csv", "{dir}/controller_state.csv"),
    (["plot", "{log}", "--out", "{dir}"], "--out", "{dir}/tracking_leg1.png"),
    (["dbc", "{log}", "--out", "{dir}", "--force"], "--out", "{dir}/valves.dbc"),
]


@pytest.mark.parametrize(("argv", "flag", "target"), WRITERS)
def test_no_command_overwrites_an_mcap_log(
    sample: Sample,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    flag: str,
    target: str,
) -> None:
    """`export --blf emulator.mcap controller.mcap` exited 0 and destroyed emulator.mcap."""
    names = {"log": str(sample.path), "other": str(tmp_path / "emulator.mcap")}
    names["dir"] = str(tmp_path / "out")
    victim = Path(target.format(**names))
    victim.parent.mkdir(exist_ok=True)
    shutil.copy(sample.path, victim)
    before = victim.read_bytes()
    assert main(["log", *(a.format(**names) for a in argv)]) == 1
    assert _one_error(capsys) == f"error: {flag}: {victim} is an MCAP log; refusing to overwrite it"
    assert victim.read_bytes() == before
    assert sorted(victim.parent.iterdir()) == [victim]  # nothing else written either


@pytest.mark.parametrize(
    "argv",
    [
        ["export", "{log}", "--asc", "{old}"],
        ["export", "{log}", "--candump", "{old}"],
        ["decode", "{log}", "--out", "{old}"],
    ],
)
def test_other_existing_files_are_overwritten(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    old = tmp_path / "old.txt"
    old.write_text("an earlier export\n")
    assert main(["log", *(a.format(log=sample.path, old=old) for a in argv)]) == 0
    capsys.readouterr()
    assert "an earlier export" not in old.read_text() and old.stat().st_size > 100


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["export", "{log}", "--asc", "{missing}/x.asc"], "--asc"),
        (["export", "{log}", "--blf", "{missing}/x.blf"], "--blf"),
        (["export", "{log}", "--candump", "{missing}/x.log"], "--candump"),
        (["decode", "{log}", "--out", "{missing}/x.jsonl"], "--out"),
        (["recover", "{log}", "{missing}/x.mcap"], "OUT"),
    ],
)
def test_a_file_in_a_missing_folder_names_the_option(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], flag: str
) -> None:
    """It was `error: [Errno 2] No such file or directory: ...`, no option named."""
    missing = tmp_path / "no" / "such"
    assert main(["log", *(a.format(log=sample.path, missing=missing) for a in argv)]) == 1
    assert _one_error(capsys) == f"error: {flag}: folder {missing} does not exist"
    assert not (tmp_path / "no").exists()


def test_a_missing_output_folder_is_created(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A DIR output is created with its parents, as before."""
    out = tmp_path / "a" / "b"
    assert main(["log", "export", str(sample.path), "--csv", str(out / "csv")]) == 0
    assert main(["log", "dbc", str(sample.path), "--out", str(out / "dbc")]) == 0
    capsys.readouterr()
    assert (out / "csv" / "controller_state.csv").is_file()
    assert (out / "dbc" / "valves.dbc").is_file()


#: A place no one can create files in, root included (procfs takes no new entries).
UNWRITABLE = Path("/proc/hil-test-unwritable")


@pytest.mark.parametrize(
    ("argv", "flag", "target"),
    [
        (["export", "{log}", "--asc", "{bad}.asc"], "--asc", "{bad}.asc"),
        (["export", "{log}", "--candump", "{bad}.log"], "--candump", "{bad}.log"),
        (["decode", "{log}", "--out", "{bad}.jsonl"], "--out", "{bad}.jsonl"),
        (["recover", "{log}", "{bad}.mcap"], "OUT", "{bad}.mcap"),
        (["export", "{log}", "--csv", "{bad}/csv"], "--csv", "{bad}/csv"),
        (["plot", "{log}", "--out", "{bad}/png"], "--out", "{bad}/png"),
        (["dbc", "{log}", "--out", "{bad}/dbc"], "--out", "{bad}/dbc"),
    ],
)
def test_an_unwritable_output_names_the_option(
    sample: Sample, capsys: pytest.CaptureFixture[str], argv: list[str], flag: str, target: str
) -> None:
    """It was `error: [Errno 2] No such file or directory: '/proc/...'`, no option named."""
    args = [a.format(log=sample.path, bad=UNWRITABLE) for a in argv]
    assert main(["log", *args]) == 1
    line = _one_error(capsys)
    assert line.startswith(f"error: {flag}: cannot write {target.format(bad=UNWRITABLE)} ("), line


def test_the_write_check_leaves_nothing_behind(tmp_path: Path) -> None:
    # a new FILE output is opened and removed again; an existing one is not changed
    check_output_file(tmp_path / "new.asc", "--asc")
    assert list(tmp_path.iterdir()) == []
    old = tmp_path / "old.asc"
    old.write_bytes(b"kept")
    check_output_file(old, "--asc")
    assert old.read_bytes() == b"kept"
    # a DIR output and the parents it made are removed again (the command makes them)
    check_output_dir(tmp_path / "a" / "b", "--csv", "*.csv")
    assert list(tmp_path.iterdir()) == [old]
    # a FIFO is not opened (that would block, or end its reader's input)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    check_output_file(fifo, "--candump")
    check_output_file("/dev/null", "--candump")


def test_writable_dir_keeps_the_folder_and_names_a_file_in_the_way(tmp_path: Path) -> None:
    assert writable_dir(tmp_path / "x" / "y", "--out") == tmp_path / "x" / "y"
    assert (tmp_path / "x" / "y").is_dir() and list((tmp_path / "x" / "y").iterdir()) == []
    (tmp_path / "f").write_text("")
    for p in (tmp_path / "f", tmp_path / "f" / "g"):
        with pytest.raises(
            LogFileError, match=f"^--out: {tmp_path / 'f'} is a file, not a folder$"
        ):
            writable_dir(p, "--out")
    with pytest.raises(LogFileError, match=r"^--out: cannot write /proc/hil-test-unwritable/z"):
        writable_dir(UNWRITABLE / "z", "--out")


def test_the_write_check_keeps_a_dangling_symlink(tmp_path: Path) -> None:
    """A link to a file not there yet: the check opened (created) its target and then
    removed the link, so the export replaced the link with a plain file."""
    target = tmp_path / "target" / "out.asc"
    target.parent.mkdir()
    link = tmp_path / "link.asc"
    link.symlink_to(target)
    check_output_file(link, "--asc")
    assert link.is_symlink() and not target.exists()
