"""Atomic file writes: a reader (or an interrupted run) never sees half a file or half a
set of files; and the check, before any work, that a command's output folder can be
written.

Files and folders are created with the modes the umask allows (0644 and 0755 under the
usual umask 022), as any other program's outputs are: the temporary file of
:func:`atomic_write` is opened with mode 0666 (the kernel applies the umask), not with
:func:`tempfile.mkstemp`'s 0600.
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
import secrets
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, BinaryIO

from rhc_toolbox.errors import ScenarioError

_ATTEMPTS = 100  # random names tried before giving up (tempfile's own limit is 10,000)


def _new_temporary(folder: Path, name: str) -> tuple[int, Path]:
    """Create and open a new file ``.NAME.XXXXXXXX`` in ``folder``, exclusively, with mode
    0666 less the umask; return its descriptor and path."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(_ATTEMPTS):
        path = folder / f".{name}.{secrets.token_hex(4)}"
        try:
            return os.open(path, flags, 0o666), path
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name for {name} in {folder}")  # pragma: no cover


def atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Call ``write`` on a temporary file in ``path``'s folder, then rename it over ``path``.

    The file gets mode 0666 less the umask (0644 under umask 022). On any exception
    (KeyboardInterrupt included) the temporary file is removed and ``path`` is left as
    it was.
    """
    fd, tmp = _new_temporary(path.parent, path.name)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_csv(path: Path, rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> None:
    """Write ``rows`` (one mapping per row) as CSV with a header, atomically."""
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, list(columns))
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(path, lambda f: f.write(buffer.getvalue().encode("utf-8")))


@contextlib.contextmanager
def staged_directory(target: Path) -> Iterator[Path]:
    """Write a command's outputs into a staging folder beside ``target``; move each file
    into ``target`` only when the ``with`` block completes.

    ``target`` and its missing parents are created with mode 0777 less the umask (0755
    under umask 022); the files keep the modes they were written with. On any exception
    (KeyboardInterrupt included) the staging folder is removed and ``target`` is left as
    it was: an interrupted command leaves nothing partial. :func:`check_writable` with
    ``staged=True`` checks, before any work, that this will succeed.
    """
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        yield staging
        target.mkdir(parents=True, exist_ok=True)
        for path in sorted(staging.iterdir()):
            os.replace(path, target / path.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


@contextlib.contextmanager
def output_lock(target: Path, field: str) -> Iterator[None]:
    """Hold ``target`` for this process while the ``with`` block writes into it: a second
    command given the same output folder meanwhile refuses, in one line, before any work.

    The lock is an exclusive, non-blocking ``flock`` on ``.NAME.lock`` beside
    ``target`` (in its parent, created if missing, as :func:`staged_directory` does): the
    kernel releases it when the process ends however it ends, so a killed command never
    leaves a folder locked. The lock file is removed on the way out.

    Raises
    ------
    ScenarioError
        Under ``field``: another process holds ``target``.
    """
    import fcntl  # POSIX; the toolbox runs on Linux (DESIGN.md §1)

    path = target.parent / f".{target.name}.lock"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
    except OSError as error:  # e.g. a writable folder in a read-only parent
        reason = error.strerror or type(error).__name__
        raise ScenarioError(
            field,
            f"cannot create the lock {str(path)!r} that keeps a second command out of "
            f"{str(target)!r}: {reason}; give a folder whose parent can be written",
        ) from None
    while True:  # until the file locked is the one at ``path`` (not one just removed)
        handle = path.open("a+b")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            raise ScenarioError(
                field,
                f"another rhc-toolbox command is writing {str(target)!r}; wait for it to "
                "end or give another folder",
            ) from None
        with contextlib.suppress(FileNotFoundError):
            if os.stat(path).st_ino == os.fstat(handle.fileno()).st_ino:
                break
        handle.close()
    try:
        yield
    finally:
        path.unlink(missing_ok=True)
        handle.close()


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (a broken link counts as existing)."""
    existing = path
    while not os.path.lexists(existing) and existing.parent != existing:
        existing = existing.parent
    return existing


def _unwritable(field: str, shown: Path, why: str) -> ScenarioError:
    return ScenarioError(
        field, f"must be a folder that can be created and written (got {str(shown)!r}: {why})"
    )


def _probe(folder: Path, field: str, shown: Path) -> None:
    """Raise unless a folder can be created in ``folder``'s nearest existing ancestor
    (which must be a folder); the probe folder is removed again."""
    existing = _nearest_existing(folder)
    if not existing.is_dir():
        what = "a file" if existing.is_file() else "not a folder"
        where = "it is" if existing == shown else f"{str(existing)!r} is"
        raise _unwritable(field, shown, f"{where} {what}")
    try:
        probe = tempfile.mkdtemp(prefix=".rhc-toolbox-probe-", dir=existing)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise _unwritable(field, shown, f"cannot create files in {existing}: {reason}") from None
    os.rmdir(probe)


def check_writable(
    folder: str | Path,
    field: str,
    *,
    files: Iterable[str] = (),
    folders: Iterable[str] = (),
    staged: bool = False,
) -> Path:
    """Check, before any work, that a command can write its outputs into ``folder``.

    ``folder`` must be an existing folder, or one whose nearest existing ancestor is a
    folder; in either, a probe folder is created and removed (nothing else is touched,
    no missing parent is created). ``files`` (names inside ``folder``) must not be
    folders, ``folders`` must be folders where they exist.

    Parameters
    ----------
    folder
        The output folder.
    field
        The option or argument that named it (``"--out"``), for the message.
    files, folders
        Names inside ``folder`` that the command will write as files, or as folders.
    staged
        The outputs are staged beside ``folder`` (:func:`staged_directory`): its parent
        must be writable too.

    Returns
    -------
    Path
        ``folder`` as a :class:`~pathlib.Path`.

    Raises
    ------
    ScenarioError
        Naming ``field``, the folder and why it cannot be written.
    """
    target = Path(folder)
    _probe(target, field, target)
    if staged and _nearest_existing(target.parent) != _nearest_existing(target):
        _probe(target.parent, field, target)
    for name in files:
        if (target / name).is_dir():
            raise _unwritable(field, target, f"{str(target / name)!r} is a folder, not a file")
    for name in folders:
        path = target / name
        if os.path.lexists(path) and not path.is_dir():
            raise _unwritable(field, target, f"{str(path)!r} is not a folder")
    return target
