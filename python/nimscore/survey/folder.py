"""The survey folder is owned by one run: an exclusive lock on ``OUT/.nimscore.lock``.

:func:`lock_folder` takes a non-blocking ``fcntl.flock`` on a lock file inside the
survey folder (as the archive store locks its folder,
:mod:`nimscore.archive.store`). A second survey, a ``--resume`` or a
``nimscore sediment`` writing into the same folder is refused with a
:class:`FolderLockedError` while the first one runs, instead of both writing
``raw.852`` and ``pings.csv`` at once. The lock is released when the block ends,
and by the kernel when the process dies (a crash leaves no stale lock: the file
stays, empty, but nobody holds it). The file's name starts with a dot, so
``files.json`` does not list it.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> tmp = tempfile.TemporaryDirectory()
>>> with lock_folder(Path(tmp.name)):
...     try:
...         with lock_folder(Path(tmp.name)):
...             pass
...     except FolderLockedError as exc:
...         print("refused")
refused
>>> tmp.cleanup()
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from ..errors import NimscoreError

__all__ = ["LOCK_NAME", "FolderLockedError", "lock_folder"]

#: The lock file inside a survey folder.
LOCK_NAME = ".nimscore.lock"


class FolderLockedError(NimscoreError, OSError):
    """Another process holds the survey folder (a survey, resume or sediment run)."""


@contextlib.contextmanager
def lock_folder(folder: Path, *, what: str = "survey") -> Iterator[None]:
    """Hold ``folder`` (created if missing) for this process during the block.

    Parameters
    ----------
    folder : Path
        The survey folder.
    what : str
        What this run is, for the message of the one refused.

    Raises
    ------
    FolderLockedError
        If another process holds the folder (non-blocking: refused at once).
    """
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: one writer by convention
            yield
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise FolderLockedError(
                f"{folder}: another nimscore process is writing this survey folder "
                f"(it holds {LOCK_NAME}); wait for it to end, or give this {what} another "
                "folder"
            ) from None
        yield
    finally:
        os.close(fd)
