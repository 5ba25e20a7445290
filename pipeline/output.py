"""Writing outputs so that a failed run never leaves, or destroys, results — or anything else.

Outputs are written into a hidden staging folder beside their destination and moved into place
only when everything was written. The program replaces only what it can prove it wrote: every
folder it writes carries an ownership file (:data:`OWNER_FILE`, JSON: the program, its version,
the writing process and host, the files it put there). A result folder is replaced only when
everything in it is listed there, and a file only when its folder's ownership file lists it;
anything else in the way — the user's own folder or file, an input inside ``--out``, a file
added to a result folder — is an :class:`OutputError` naming it, and nothing is touched.

Staging folders and partial files (:func:`partial_file`) of a run that died (killed, power
lost) are removed by the next run that writes beside them: those whose writer process no
longer exists on this host.
A live run's staging folders are never touched. :func:`locked` holds a lock per output
folder, so two runs writing into one folder do not interleave.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import socket
import tempfile
from pathlib import Path
from typing import Iterable, Iterator

from filelock import FileLock, Timeout

from . import __version__
from .errors import PipelineError

__all__ = ["OutputError", "OWNER_FILE", "LOCK_FILE", "staged_dir", "staged_files", "owned",
           "check_replaceable", "clean_stale", "locked", "partial_file"]

OWNER_FILE = ".analyse-output"
LOCK_FILE = ".analyse.lock"
_STAGES = (".partial-", ".old-")


class OutputError(PipelineError):
    """An output cannot be written without touching something the program did not write."""


def _owner(folder: Path) -> dict | None:
    try:
        got = json.loads((folder / OWNER_FILE).read_text())
    except (OSError, ValueError):
        return None
    return got if isinstance(got, dict) and got.get("program") == "analyse" else None


def owned(folder: Path) -> bool:
    """Whether the program may replace ``folder`` as a whole: it has a valid ownership file
    and everything in it is listed there (a file the user added since keeps it)."""
    folder = Path(folder)
    if not folder.is_dir() or folder.is_symlink():
        return False
    owner = _owner(folder)
    if owner is None:
        return False
    try:
        entries = {p.name for p in folder.iterdir()} - {OWNER_FILE, LOCK_FILE}
    except OSError:
        return False
    return entries <= set(owner.get("files", ()))


def _mark(folder: Path, files: Iterable[str] = ()) -> None:
    (folder / OWNER_FILE).write_text(json.dumps({
        "program": "analyse", "version": __version__, "pid": os.getpid(),
        "host": socket.gethostname(), "files": sorted(set(files))}, indent=1) + "\n")


def _alive(owner: dict) -> bool:
    """Whether the process that wrote ``owner`` may still run (on another host: assume so)."""
    if owner.get("host") != socket.gethostname():
        return True
    try:
        os.kill(int(owner.get("pid", -1)), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, OverflowError):
        return True
    return True


def _is_stage(path: Path) -> bool:
    return path.name.startswith(".") and any(s in path.name for s in _STAGES)


_PARTIAL_FILE = re.compile(r"^\..+\.partial@(?P<host>.+)@(?P<pid>\d+)(\.[A-Za-z0-9]+)?$")


def partial_file(final: Path) -> Path:
    """The hidden name a single output file (an overlay video) is written under until it is
    complete; it names the writing process, so that :func:`clean_stale` can tell a dead run's
    leftover from a live run's file."""
    final = Path(final)
    return final.with_name(f".{final.stem}.partial@{socket.gethostname()}@{os.getpid()}"
                           f"{final.suffix or '.mp4'}")


def clean_stale(parent: Path) -> None:
    """Remove the staging folders and partial files in ``parent`` left by runs that died
    (their writer process is gone); live runs' and anything not marked as the program's
    stay."""
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return
    for p in entries:
        owner = _owner(p) if _is_stage(p) and p.is_dir() and not p.is_symlink() else None
        if owner is not None and not _alive(owner):
            shutil.rmtree(p, ignore_errors=True)
        m = _PARTIAL_FILE.match(p.name)
        if m and p.is_file() and not _alive({"host": m["host"], "pid": m["pid"]}):
            with contextlib.suppress(OSError):
                p.unlink()


def _new_stage(parent: Path, prefix: str) -> Path:
    tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)       # as a plain mkdir would make it (mkdtemp: 0700)
    _mark(tmp)
    return tmp


def _in_the_way(path: Path, what: str) -> OutputError:
    return OutputError(f"{path}: is in the way of the {what} and is not (wholly) analyse's own "
                       f"output; nothing was changed: move it away or choose another --out")


def _make_dir(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{folder}: exists and is not a folder") from None
    except PermissionError:
        raise OutputError(f"{folder}: permission denied (cannot write the results there)") \
            from None
    except OSError as exc:
        raise OutputError(f"{folder}: cannot be made ({exc.strerror})") from None
    if not folder.is_dir():
        raise OutputError(f"{folder}: exists and is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{folder}: permission denied (cannot write the results there)")


def check_replaceable(final: Path, inputs: Iterable[Path | None] = ()) -> None:
    """Raise :class:`OutputError` unless ``final`` is absent or wholly the program's, and
    holds none of ``inputs`` (call it before long work, so that the work is not done in
    vain)."""
    final = Path(final)
    where = final.resolve()
    for item in inputs:
        if item is None:
            continue
        item = Path(item).resolve()
        if item == where or where in item.parents:
            raise OutputError(f"{final}: is where the results would go, but it holds the input "
                              f"{item}; nothing was changed: choose another --out")
    if (final.exists() or final.is_symlink()) and not owned(final):
        raise _in_the_way(final, "results")


@contextlib.contextmanager
def staged_dir(final: Path) -> Iterator[Path]:
    """Yield a staging folder that replaces ``final`` as a whole on success.

    ``final`` may be absent or a folder this program wrote; anything else there is an
    :class:`OutputError` before any work (and again before the move). On an exception the
    staging folder is removed and ``final`` is left as it was.
    """
    final = Path(final)
    _make_dir(final.parent)
    check_replaceable(final)
    clean_stale(final.parent)
    tmp = None
    try:
        tmp = _new_stage(final.parent, f".{final.name}.partial-")
        yield tmp
        _mark(tmp, (p.name for p in tmp.iterdir() if p.name != OWNER_FILE))
        check_replaceable(final)
    except BaseException:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if final.exists():
        old = _new_stage(final.parent, f".{final.name}.old-")
        os.replace(final, old / final.name)
    os.replace(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def staged_files(directory: Path, *, named: bool = False) -> Iterator[Path]:
    """Yield a staging folder whose files are moved into ``directory`` on success.

    Other files already in ``directory`` are kept. A file of the same name is replaced only if
    the program wrote it (it is listed in the directory's ownership file) or, with ``named``,
    if the user named it as the output (``render OUT``, ``calibrate -o``); a folder in the
    way only by a folder of frames, and only if it is wholly the program's (:func:`owned`).
    Nothing is moved into place unless every item can be.
    """
    directory = Path(directory)
    _make_dir(directory)
    clean_stale(directory)
    tmp = _new_stage(directory, ".partial-")
    try:
        yield tmp
        items = sorted(p for p in tmp.iterdir() if p.name != OWNER_FILE)
        mine = set((_owner(directory) or {}).get("files", ()))
        for item in items:
            dest = directory / item.name
            if item.is_dir():              # a folder of frames: replaces only its own kind
                _mark(item, (p.name for p in item.iterdir()))
                if (dest.exists() or dest.is_symlink()) and not owned(dest):
                    raise _in_the_way(dest, f"folder {item.name}")
            elif dest.is_dir() and not dest.is_symlink():
                raise _in_the_way(dest, f"file {item.name}")
            elif (dest.exists() or dest.is_symlink()) and not named and item.name not in mine:
                raise _in_the_way(dest, f"file {item.name}")
        for item in items:
            dest = directory / item.name
            if dest.is_dir() and not dest.is_symlink():
                os.replace(dest, tmp / f".old-{item.name}")
            os.replace(item, dest)
        if not named:
            if (directory / OWNER_FILE).exists() and _owner(directory) is None:
                raise _in_the_way(directory / OWNER_FILE, "ownership file")
            _mark(directory, mine | {p.name for p in items})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def locked(folder: Path) -> Iterator[None]:
    """Hold the output lock of ``folder`` (made if missing) while writing into it; another
    run holding it is an :class:`OutputError` at once, naming the folder. A folder made here
    that holds nothing but the lock afterwards (the run failed) is removed again."""
    folder = Path(folder)
    made = not folder.exists()
    _make_dir(folder)
    lock = FileLock(str(folder / LOCK_FILE), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise OutputError(f"{folder}: another analyse run is writing results there (it holds "
                          f"{folder / LOCK_FILE}); wait for it or choose another --out") \
            from None
    except OSError as exc:
        raise OutputError(f"{folder}: cannot lock it ({exc.strerror})") from None
    try:
        yield
    finally:
        lock.release()
        if made:             # a run that wrote nothing leaves no folder it made behind
            with contextlib.suppress(OSError):
                if [p.name for p in folder.iterdir()] == [LOCK_FILE]:
                    (folder / LOCK_FILE).unlink()
                    folder.rmdir()
