"""Output paths of the ``hil log`` commands: checked before anything is written.

A review command never destroys logged data: a file it would write that is an MCAP log
(it starts with the MCAP magic, `hil.logs.chunks.MAGIC`, complete or truncated) is refused,
whatever its name; any other existing file (an old ``.asc``, ``.csv``) is overwritten. Each
problem is a one-line `LogFileError` naming the option (``flag``):

- a FILE output (``export --asc/--blf/--candump``, ``decode --out``, ``recover OUT``) must be
  in an existing folder, and must not be a folder;
- a DIR output (``export --csv``, ``plot --out``, ``dbc --out``) is created with its parents
  if missing; it must not be a file, nor be below one;
- either must be writable: the check opens a FILE output for appending (a new one is removed
  again; a device or FIFO is not opened) and creates and removes a file in a DIR output, so
  that a read-only or virtual file system fails before any work, naming the option.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from hil.errors import LogFileError
from hil.logs.chunks import MAGIC


def is_mcap_log(path: str | Path) -> bool:
    """True if ``path`` is a regular file that starts with the MCAP magic.

    Only regular files are read (not ``/dev/stdout``, a FIFO or a terminal, which reading
    would block or consume); a file that cannot be read counts as not a log.
    """
    p = Path(path)
    with contextlib.suppress(OSError):
        if p.is_file():
            with p.open("rb") as f:
                return f.read(len(MAGIC)) == MAGIC
    return False


def _refuse_mcap(path: Path, flag: str) -> None:
    if is_mcap_log(path):
        raise LogFileError(f"{flag}: {path} is an MCAP log; refusing to overwrite it")


def check_output_file(path: str | Path, flag: str) -> None:
    """Refuse a FILE output that is an MCAP log, a folder, or in a folder that is missing.

    Parameters
    ----------
    path : str or Path
        The file the command will write (created or overwritten).
    flag : str
        The option that gave it, for the message (``--asc``, ``OUT``).

    Raises
    ------
    LogFileError
        ``path`` is empty, a folder or an MCAP log, or its folder does not exist or is not
        a folder.
    """
    if not str(path):
        raise LogFileError(f"{flag}: empty path")
    p = Path(path)
    if p.is_dir():
        raise LogFileError(f"{flag}: {p} is a folder; give a file name")
    folder = p.parent
    if not folder.exists():
        raise LogFileError(f"{flag}: folder {folder} does not exist")
    if not folder.is_dir():
        raise LogFileError(f"{flag}: {folder} is not a folder")
    _refuse_mcap(p, flag)
    _probe_file(p, flag)


def _cannot_write(flag: str, path: Path, err: OSError) -> LogFileError:
    return LogFileError(f"{flag}: cannot write {path} ({err.strerror or err})")


def _probe_file(p: Path, flag: str) -> None:
    """Open ``p`` for appending (nothing is written), removing it again if it was new."""
    if p.is_symlink():
        return  # opening one creates its target, and removing it would remove the link
    existed = p.exists()
    if existed and not p.is_file():
        return  # /dev/stdout, a FIFO (opening one would block or end its reader's input)
    try:
        with p.open("ab"):
            pass
    except OSError as err:
        raise _cannot_write(flag, p, err) from None
    if not existed:
        with contextlib.suppress(OSError):
            p.unlink()


def check_output_dir(path: str | Path, flag: str, pattern: str) -> None:
    """Refuse a DIR output that is a file or below one, or that holds an MCAP log the
    command could overwrite.

    Parameters
    ----------
    path : str or Path
        The folder the command writes into (created with its parents if missing).
    flag : str
        The option that gave it, for the message (``--csv``, ``--out``).
    pattern : str
        Glob of the names the command writes there (``*.png``): every existing file that
        matches is checked, so the check holds whatever names the log's contents give.

    Raises
    ------
    LogFileError
        ``path`` is empty or a file, a parent of it is a file, or a matching file in it is
        an MCAP log.
    """
    if not str(path):
        raise LogFileError(f"{flag}: empty path")
    p = Path(path)
    ancestor = next((a for a in (p, *p.parents) if a.exists()), None)
    if ancestor is not None and not ancestor.is_dir():
        raise LogFileError(f"{flag}: {ancestor} is a file, not a folder")
    if p.is_dir():
        for f in sorted(p.glob(pattern)):
            _refuse_mcap(f, flag)
    writable_dir(p, flag, keep=False)


def writable_dir(path: str | Path, flag: str, *, keep: bool = True) -> Path:
    """Create the folder ``path`` (with its parents) and a file in it, to show it writable.

    The file is removed again; so are the folders it made when ``keep`` is False (the
    command makes them again when it writes). Returns ``path``.

    Raises
    ------
    LogFileError
        ``path`` or a parent of it is a file, or ``path`` cannot be created or written;
        naming ``flag`` (the option or key).
    """
    p = Path(path)
    ancestor = next((a for a in (p, *p.parents) if a.exists()), None)
    if ancestor is not None and not ancestor.is_dir():
        raise LogFileError(f"{flag}: {ancestor} is a file, not a folder")
    made = [] if keep else [a for a in (p, *p.parents) if not a.exists()]
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=".hil-write-check-", dir=p)
        os.close(fd)
        os.unlink(name)
    except OSError as err:
        raise _cannot_write(flag, p, err) from None
    finally:
        for a in made:  # deepest first
            with contextlib.suppress(OSError):
                a.rmdir()
    return p
