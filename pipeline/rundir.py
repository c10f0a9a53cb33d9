"""Output folders of the commands: checked before any work, one writer at a time, fresh or explicitly
replaced, and nothing left behind by a command that fails.

Every command that writes a folder (``simulate``, ``optimize``, ``python -m analysis frequency``, ...) opens
it through :class:`OutputFolder`::

    from pipeline.rundir import OutputFolder, add_force_option

    add_force_option(parser)                      # --force, with the help text every command shares
    check_output_path(args.out)                   # optional: refuse a bad --out before slow set-up work
    with OutputFolder(args.out, "simulate", force=args.force) as out:
        ...write files into out.path...

What it guarantees:

- **A usable path, checked first.** :func:`check_output_path` refuses an ``--out`` that is a file, lies
  under a file, or lies in a folder this process cannot write, naming the path, before anything runs.
- **One writer per folder.** An exclusive lock (``DIR/.lock``, an ``flock`` held for the whole command) is
  taken before anything is written; a second command on the same folder is refused at once, naming the
  holder's PID and command. The kernel releases the lock when its holder dies, however it dies, so a lock
  left by a dead process is taken over (and said so). The lock file is removed when the command ends.
- **A fresh folder or an explicit replacement.** A folder that already holds files is refused unless
  ``force`` (its contents are deleted first) or ``resume`` (the command continues what is there) is given.
  Both only touch folders that a run of this tool wrote (they carry ``DIR/.run.json``, which records the
  command that made them); any other non-empty folder is refused, so ``--force`` never deletes a user's
  files.
- **Nothing left by a failure.** When the command raises (bad input found late, an interruption, a bug),
  every file and folder it created is removed, except those matching ``keep_on_failure`` (e.g. checkpoints,
  so that ``--resume`` can continue), and so are the folders it created if they end up empty.
"""

from __future__ import annotations

import errno
import fnmatch
import json
import logging
import os
import shutil
import socket
import sys
import time
from pathlib import Path

from pipeline.files import atomic_write_text

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None
    import msvcrt

log = logging.getLogger("pipeline.rundir")

LOCK_NAME = ".lock"
MARKER_NAME = ".run.json"
MARKER_FORMAT = "pipeline output folder"


class OutputFolderError(OSError):
    """An output folder that cannot be used: a bad path, a folder in use, or one that is occupied."""


class FolderInUseError(OutputFolderError):
    """Another live process holds the folder's lock."""


def add_force_option(parser) -> None:
    """The --force option every command that writes a folder shares."""
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace the results in --out (a folder written by an earlier run: its files are deleted first)",
    )


def check_output_path(path: Path) -> None:
    """Refuse an output folder path that cannot become a writable folder, naming it and why.

    Checked: the path is not a file, does not lie under a file, and its nearest existing folder can be
    written by this process. Run it before slow work, so that a bad ``--out`` costs nothing.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputFolderError(
            f"--out {path} is a file; expected a folder (a new one, or one of earlier results)"
        )
    ancestor = path
    while not ancestor.exists():
        if ancestor.parent == ancestor:
            break
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputFolderError(f"--out {path} lies under the file {ancestor}; expected a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        what = "write in" if ancestor == path else "create a folder in"
        raise OutputFolderError(f"--out {path}: cannot {what} {ancestor} (permission denied)")


def _holder(lock_path: Path) -> dict:
    try:
        return json.loads(lock_path.read_text() or "{}")
    except (OSError, ValueError):
        return {}


def _describe(holder: dict) -> str:
    if not holder.get("pid"):
        return "a process that is starting"
    text = f"PID {holder['pid']}"
    if holder.get("host") and holder["host"] != socket.gethostname():
        text += f" on {holder['host']}"
    if holder.get("command"):
        text += f" ({holder['command']}"
        text += f", since {holder['started_utc']})" if holder.get("started_utc") else ")"
    return text


def _try_lock(fd: int) -> bool:
    """Take the exclusive lock on an open file without waiting; False if another process holds it."""
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        else:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    except OSError as exc:
        if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            return False
        raise
    return True


class FolderLock:
    """The exclusive lock of one folder (``folder/.lock``), for one process; see the module docstring."""

    def __init__(self, folder: Path, command: str):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.command = command
        self._fd: int | None = None
        #: the record of the dead process whose lock this one took over, if any
        self.taken_over: dict | None = None

    def acquire(self) -> FolderLock:
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise OutputFolderError(
                    f"--out {self.folder}: cannot create its lock file: {exc.strerror}"
                ) from exc
            try:
                locked = _try_lock(fd)
            except OSError as exc:
                os.close(fd)
                raise OutputFolderError(
                    f"--out {self.folder}: cannot lock it ({exc.strerror}); the file system does not support "
                    "file locks, choose a folder on a local disk"
                ) from exc
            if not locked:
                os.close(fd)
                raise FolderInUseError(
                    f"--out {self.folder} is in use by {_describe(_holder(self.path))}; wait for it to "
                    "finish, stop it, or choose another --out"
                )
            # The previous holder removes the file when it ends: make sure we locked the file that is there.
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self._fd = fd
        previous = _holder(self.path)
        if previous.get("pid"):
            self.taken_over = previous
            log.warning(
                "%s: taking over the lock left by %s, which is no longer running",
                self.folder,
                _describe(previous),
            )
        record = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": self.command,
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(record).encode(), 0)
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            os.unlink(self.path)  # while still holding it, so nobody locks a file that is about to go
        except FileNotFoundError:
            pass
        os.close(self._fd)
        self._fd = None


def _remove(target: Path) -> None:
    try:
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        else:
            target.unlink()
    except FileNotFoundError:
        pass


class OutputFolder:
    """An output folder held for one command; see the module docstring.

    path: the folder; command: what runs (for the lock and the marker, e.g. "simulate"); force: replace
    earlier results; resume: continue earlier results (the command checks that they belong to it);
    resumable: the command has a --resume option (the refusal of an occupied folder mentions it);
    keep_on_failure: glob patterns of files kept when the command fails (e.g. "checkpoint_*.json").
    """

    def __init__(
        self,
        path: Path,
        command: str,
        *,
        force: bool = False,
        resume: bool = False,
        resumable: bool = False,
        keep_on_failure: tuple[str, ...] = (),
    ):
        if force and resume:
            raise ValueError(
                "--force and --resume exclude each other: --force discards what --resume continues"
            )
        self.path = Path(path)
        self.command = command
        self.force = force
        self.resume = resume
        self.resumable = resumable or resume
        self.keep_on_failure = keep_on_failure
        self._created: list[Path] = []
        self._before: set[str] = set()
        self._lock: FolderLock | None = None

    def __enter__(self) -> OutputFolder:
        check_output_path(self.path)
        self._make_folders()
        try:
            self._lock = FolderLock(self.path, self.command).acquire()
            self._claim()
        except BaseException:
            self._release(failed=True)
            raise
        return self

    def _make_folders(self) -> None:
        missing = []
        folder = self.path
        while not folder.exists():
            missing.append(folder)
            folder = folder.parent
        for folder in reversed(missing):
            try:
                folder.mkdir()
            except FileExistsError:  # made by a concurrent command: not ours to remove
                continue
            except OSError as exc:
                self._remove_created()
                raise OutputFolderError(f"--out {self.path}: cannot create {folder}: {exc.strerror}") from exc
            self._created.append(folder)

    def _entries(self) -> set[str]:
        return {p.name for p in self.path.iterdir() if p.name != LOCK_NAME}

    def _claim(self) -> None:
        entries = self._entries()
        ours = MARKER_NAME in entries
        if entries and not ours:
            shown = ", ".join(sorted(entries)[:5]) + (", ..." if len(entries) > 5 else "")
            raise OutputFolderError(
                f"--out {self.path} is not empty ({shown}) and was not written by this tool; choose a new "
                "or empty folder"
            )
        if entries and self.force:
            for name in entries:
                _remove(self.path / name)
            entries = set()
        elif entries and not self.resume:
            results = sorted(entries - {MARKER_NAME})
            shown = ", ".join(results[:4]) + (", ..." if len(results) > 4 else "")
            raise OutputFolderError(
                f"--out {self.path} already holds results of an earlier run ({shown}); pass --force to "
                "replace them, or choose another --out"
                + ("; pass --resume to continue that run" if self.resumable else "")
            )
        self._before = entries
        if MARKER_NAME not in entries:
            atomic_write_text(
                self.path / MARKER_NAME,
                json.dumps(
                    {
                        "format": MARKER_FORMAT,
                        "command": self.command,
                        "argv": sys.argv[1:],
                        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    },
                    indent=2,
                )
                + "\n",
            )

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is not None:
                self._remove_new_files()
        finally:
            self._release(failed=exc_type is not None)

    def _remove_new_files(self) -> None:
        new = self._entries() - self._before
        kept = {n for n in new if any(fnmatch.fnmatch(n, pattern) for pattern in self.keep_on_failure)}
        if kept:
            kept.add(MARKER_NAME)  # what is kept can be resumed or replaced later
        for name in new - kept:
            _remove(self.path / name)

    def _release(self, failed: bool) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None
        if failed:
            self._remove_created()

    def _remove_created(self) -> None:
        for folder in reversed(self._created):
            try:
                folder.rmdir()  # only if empty
            except OSError:
                break
        self._created = []
