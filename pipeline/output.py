"""Writing outputs so that a failed run never leaves, or destroys, results — or anything else.

Outputs are written into a hidden staging folder beside their destination and moved into place
only when everything was written. The program replaces only what it can prove it wrote: every
folder it writes carries an ownership file (:data:`OWNER_FILE`, JSON: the program, its version,
the writing process and host, the files it put there). A result folder is replaced only when
everything in it is listed there, and a file only when its folder's ownership file lists it
as it was written (its size and modification time): anything else in the way — the user's own
folder or file, a file the user put where one of the program's was, an input inside ``--out``,
a file added to a result folder — is an :class:`OutputError` naming it, and nothing is
touched. That holds for the outputs the user names (``--overlay``, ``calibrate -o``, ``render
OUT``) as for those beside them. No output may be an input, hold one or lie inside an input
folder (:func:`check_paths`): every command checks its outputs against its inputs before any
work.

Staging folders and partial files (:func:`partial_file`) of a run that died (killed, power
lost) are removed by the next run that writes beside them: those whose writer process no
longer exists on this host.
A live run's staging folders are never touched. :func:`locked` holds a lock per output
folder, so two runs writing into one folder do not interleave.

Moving outputs into place is never cut in two by a signal: handlers wrapped in
:func:`deferred` wait for the move to end. A process told to stop can remove its staging
folders on the way out (:func:`abandon`) without unwinding through the code it was in.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import tempfile
from pathlib import Path
from typing import Callable, Iterable, Iterator

from filelock import FileLock, Timeout

from . import __version__
from .errors import PipelineError

__all__ = ["OutputError", "OWNER_FILE", "LOCK_FILE", "staged_dir", "staged_files", "owned",
           "check_paths", "check_replaceable", "check_files", "clean_stale", "discard",
           "locked", "deferred", "abandon"]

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
    and everything in it is listed there as the program wrote it (a file the user added, or
    edited, since keeps it)."""
    folder = Path(folder)
    if not folder.is_dir() or folder.is_symlink():
        return False
    owner = _owner(folder)
    if owner is None:
        return False
    try:
        entries = [p for p in folder.iterdir() if p.name not in (OWNER_FILE, LOCK_FILE)]
    except OSError:
        return False
    return all(_owns_file(owner, p) if not p.is_dir() or p.is_symlink() else
               p.name in owner.get("files", ()) and owned(p) for p in entries)


def _stamp(path: Path) -> list[int] | None:
    """What a file the program wrote looked like: its size and modification time."""
    try:
        st = path.stat()
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]


def _mark(folder: Path, files: Iterable[str] = (), stamps: dict | None = None) -> None:
    record = {"program": "analyse", "version": __version__, "pid": os.getpid(),
              "host": socket.gethostname(), "files": sorted(set(files))}
    if stamps:
        record["stamps"] = {k: stamps[k] for k in sorted(stamps)}
    (folder / OWNER_FILE).write_text(json.dumps(record, indent=1) + "\n")


def _owns_file(owner: dict | None, path: Path) -> bool:
    """Whether ``owner`` (the folder's ownership record) lists ``path`` as the program wrote
    it: listed, and unchanged since where its size and time were recorded."""
    if owner is None or path.name not in owner.get("files", ()):
        return False
    stamp = (owner.get("stamps") or {}).get(path.name)
    return stamp is None or _stamp(path) == list(stamp)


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


def clean_stale(parent: Path) -> None:
    """Remove the staging folders in ``parent`` left by runs that died (their writer process
    is gone); live runs' and anything not marked as the program's stay."""
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return
    for p in entries:
        owner = _owner(p) if _is_stage(p) and p.is_dir() and not p.is_symlink() else None
        if owner is not None and not _alive(owner):
            shutil.rmtree(p, ignore_errors=True)


_LIVE: set[Path] = set()
"""The staging folders this process is writing (what :func:`abandon` removes)."""
_moving = 0
_deferred: list[int] = []


@contextlib.contextmanager
def _into_place() -> Iterator[None]:
    """Outputs being moved into place: a signal waits until they are (:func:`deferred`)."""
    global _moving
    _moving += 1
    try:
        yield
    finally:
        _moving -= 1
        if not _moving and _deferred:
            signum = _deferred[0]
            _deferred.clear()
            signal.raise_signal(signum)          # its handler runs now


def deferred(handler: Callable) -> Callable:
    """A signal handler that waits while outputs are being moved into place (so that a
    result is never half replaced), then runs."""
    def wrapped(signum, frame):
        if _moving:
            _deferred.append(signum)
            return
        handler(signum, frame)
    return wrapped


def abandon() -> None:
    """Remove the staging folders this process is writing (it was told to stop and exits at
    once): what it had not finished is not left behind."""
    for stage in list(_LIVE):
        shutil.rmtree(stage, ignore_errors=True)
    _LIVE.clear()


def _new_stage(parent: Path, prefix: str) -> Path:
    tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    _LIVE.add(tmp)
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


def _real(path: Path) -> Path:
    """``path`` after its links (a loop, or a link to nothing, as far as it goes)."""
    return Path(os.path.realpath(path))


def _exists(path: Path) -> bool:
    """Whether ``path`` is there (a link to nothing counts); one that cannot be looked at is
    an :class:`OutputError` naming it."""
    try:
        return path.exists() or path.is_symlink()
    except OSError as exc:
        raise OutputError(f"{path}: cannot be reached ({exc.strerror})") from None


def _same(a: Path, b: Path) -> bool:
    """Whether two paths name one file or folder (after links; hard links included)."""
    if _real(a) == _real(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _within(inner: Path, outer: Path) -> bool:
    """Whether ``inner`` lies inside the folder ``outer`` (after links)."""
    return _real(outer) in _real(inner).parents


def check_paths(outputs: Iterable[Path | None], inputs: Iterable[Path | None]) -> None:
    """Raise :class:`OutputError` if an output is one of the inputs (the same file after
    links), holds one (an output folder replaced as a whole) or lies inside an input folder
    (a folder of frames): call it before any work, with everything the command writes and
    everything it reads."""
    inputs = [Path(p) for p in inputs if p is not None]
    for out in outputs:
        if out is None:
            continue
        out = Path(out)
        check_name(out)
        for item in inputs:
            if _same(out, item):
                raise OutputError(f"{out}: is an input of this run ({item}) and would be "
                                  "overwritten; nothing was changed: give the output another "
                                  "name")
            if _within(item, out):
                raise OutputError(f"{out}: is where the results would go, but it holds the "
                                  f"input {_real(item)}; nothing was changed: choose "
                                  "another --out")
            if item.is_dir() and _within(out, item):
                raise OutputError(f"{out}: lies inside the input folder {item}, which would "
                                  "change it; nothing was changed: write the output elsewhere")


def check_replaceable(final: Path, inputs: Iterable[Path | None] = ()) -> None:
    """Raise :class:`OutputError` unless ``final`` is absent or wholly the program's, and is
    none of ``inputs`` and holds none of them (call it before long work, so that the work is
    not done in vain)."""
    final = Path(final)
    check_paths([final], inputs)
    check_name(final)
    if _exists(final) and not owned(final):
        raise _in_the_way(final, "results")


STAGE_SUFFIX = ".partial-xxxxxxxx"
"""The longest a staging folder's name is beyond its final name's (and a leading dot)."""


def check_name(final: Path) -> None:
    """Raise :class:`OutputError` if ``final``'s name (or its staging folder's) is longer
    than its file system allows, before any work."""
    limit = 255
    parent = final.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    with contextlib.suppress(OSError, ValueError):
        limit = os.pathconf(parent, "PC_NAME_MAX")
    need = len(os.fsencode(final.name)) + len(STAGE_SUFFIX) + 1
    if need > limit:
        raise OutputError(f"{final}: a name of {len(final.name)} characters is too long for "
                          f"its file system ({limit} bytes, with room for the staging "
                          "folder's): rename the video or give the trial a shorter name")


def check_files(directory: Path, names: Iterable[str]) -> None:
    """Raise :class:`OutputError` unless each of ``names`` in ``directory`` is absent or a
    file the program wrote there and nobody changed since (a folder: wholly the program's)."""
    directory = Path(directory)
    mine = _owner(directory)
    for name in names:
        dest = directory / name
        if not (dest.exists() or dest.is_symlink()):
            continue
        if dest.is_dir() and not dest.is_symlink():
            if not owned(dest):
                raise _in_the_way(dest, f"folder {name}")
        elif dest.is_symlink() or not _owns_file(mine, dest):
            raise _in_the_way(dest, f"file {name}")


@contextlib.contextmanager
def staged_dir(final: Path, *, wanted: Callable[[], str | None] | None = None
               ) -> Iterator[Path]:
    """Yield a staging folder that replaces ``final`` as a whole on success.

    ``final`` may be absent or a folder this program wrote; anything else there is an
    :class:`OutputError` before any work (and again before the move). On an exception the
    staging folder is removed and ``final`` is left as it was. ``wanted``, asked just before
    the move, says why the result is no longer wanted (the batch that asked for it has
    stopped), or ``None``: then nothing is moved, and the :class:`OutputError` says why.
    """
    final = Path(final)
    _make_dir(final.parent)
    check_replaceable(final)
    clean_stale(final.parent)
    tmp = None
    try:
        tmp = _new_stage(final.parent, f".{final.name}.partial-")
        try:
            yield tmp
        except OSError as exc:                # a full disk, a quota: the result is not there
            raise OutputError(f"{final}: cannot be written ({exc.strerror or exc}); nothing "
                              "was changed") from None
        written = [p for p in tmp.iterdir() if p.name != OWNER_FILE]
        _mark(tmp, (p.name for p in written),
              {p.name: _stamp(p) for p in written if not p.is_dir()})
        check_replaceable(final)
        with _into_place():
            gone = wanted() if wanted is not None else None
            if gone:
                raise OutputError(f"{final}: not written: {gone}")
            old = None
            if final.exists():
                old = _new_stage(final.parent, f".{final.name}.old-")
                os.replace(final, old / final.name)
            try:
                os.replace(tmp, final)
            except BaseException:
                if old is not None:          # the earlier result back in its place
                    os.replace(old / final.name, final)
                raise
            _LIVE.discard(tmp)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
                _LIVE.discard(old)
    except BaseException:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            _LIVE.discard(tmp)
        raise


@contextlib.contextmanager
def staged_files(directory: Path, names: Iterable[str] = ()) -> Iterator[Path]:
    """Yield a staging folder whose files are moved into ``directory`` on success.

    Other files already in ``directory`` are kept. A file of the same name is replaced only if
    the program wrote it and nobody changed it since (:func:`check_files`), a folder in the
    way only by a folder of frames that is wholly the program's (:func:`owned`); ``names``,
    the files to be written, are checked before the block runs, and everything again before
    anything is moved: nothing is moved into place unless every item can be. The files
    written are recorded in the directory's ownership file.
    """
    directory = Path(directory)
    _make_dir(directory)
    check_files(directory, names)
    clean_stale(directory)
    tmp = _new_stage(directory, ".partial-")
    try:
        try:
            yield tmp
        except OSError as exc:                # a full disk, a quota: nothing is moved
            raise OutputError(f"{directory}: cannot be written ({exc.strerror or exc}); "
                              "nothing was changed") from None
        items = sorted(p for p in tmp.iterdir() if p.name != OWNER_FILE)
        for item in items:
            dest = directory / item.name
            if item.is_dir():              # a folder of frames: replaces only its own kind
                _mark(item, (p.name for p in item.iterdir()))
            elif dest.is_dir() and not dest.is_symlink():
                raise _in_the_way(dest, f"file {item.name}")
        check_files(directory, [p.name for p in items])
        if (directory / OWNER_FILE).exists() and _owner(directory) is None:
            raise _in_the_way(directory / OWNER_FILE, "ownership file")
        with _into_place():
            for item in items:
                dest = directory / item.name
                if dest.is_dir() and not dest.is_symlink():
                    os.replace(dest, tmp / f".old-{item.name}")
                os.replace(item, dest)
            owner = _owner(directory) or {}
            stamps = dict(owner.get("stamps") or {})
            stamps.update({p.name: _stamp(directory / p.name) for p in items
                           if not (directory / p.name).is_dir()})
            _mark(directory, set(owner.get("files", ())) | {p.name for p in items}, stamps)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        _LIVE.discard(tmp)


def discard(path: Path) -> None:
    """Remove a file the program wrote (and nobody changed since), and its entry in the
    folder's ownership file (the ownership file too when it lists nothing more); anything
    else is left as it is."""
    path = Path(path)
    owner = _owner(path.parent)
    if not _owns_file(owner, path):
        return
    with contextlib.suppress(OSError):
        path.unlink()
    files = set(owner.get("files", ())) - {path.name}
    stamps = {k: v for k, v in (owner.get("stamps") or {}).items() if k != path.name}
    with contextlib.suppress(OSError):
        if files:
            _mark(path.parent, files, stamps)
        else:
            (path.parent / OWNER_FILE).unlink()


@contextlib.contextmanager
def locked(folder: Path, inputs: Iterable[Path | None] = ()) -> Iterator[None]:
    """Hold the output lock of ``folder`` (made if missing) while writing into it; another
    run holding it is an :class:`OutputError` at once, naming the folder, and so is a folder
    that is, or lies in, one of the run's ``inputs`` (its lock file would change it). A
    folder made here that holds nothing but the lock afterwards (the run failed) is removed
    again."""
    folder = Path(folder)
    for item in inputs:
        if item is not None and Path(item).is_dir() and (_same(folder, Path(item))
                                                         or _within(folder, Path(item))):
            raise OutputError(f"{folder}: lies inside the input folder {item}, which would "
                              "change it; nothing was changed: choose another --out")
    made = not _exists(folder)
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
