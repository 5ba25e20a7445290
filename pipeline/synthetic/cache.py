"""Rendered trials kept on disk between runs, keyed by everything that makes them.

The tests render the same trials run after run. When the environment variable
``TAKEOFF_RENDER_CACHE`` names a folder (the tests set it to pytest's cache folder),
:func:`pipeline.synthetic.clips.render_trial` keeps each trial it renders there, under a key
made of its parameters, the versions of the libraries that encode and draw it and the source of
every module of this package the renderer imports (followed through), and copies the trial out
of the folder the next time it is asked for. A change to any of them is a new key; the folder
can be deleted at any time.
"""

from __future__ import annotations

import ast
import hashlib
import os
import shutil
from functools import cache
from pathlib import Path

__all__ = ["ENV", "folder", "key", "fetch", "store", "source_files"]

ENV = "TAKEOFF_RENDER_CACHE"
_PACKAGE = Path(__file__).resolve().parents[1]       # pipeline/


def folder() -> Path | None:
    """The cache folder, or ``None`` when the environment names none."""
    value = os.environ.get(ENV, "")
    return Path(value) if value else None


def _module_file(name: str) -> Path | None:
    parts = name.split(".")
    if parts[0] != _PACKAGE.name:
        return None
    base = _PACKAGE.joinpath(*parts[1:])
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imports(name: str, path: Path) -> set[str]:
    """The modules of this package that ``path`` (module ``name``) imports, anywhere in it."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)   # submodules
    return {m for m in found if _module_file(m) is not None}


@cache
def source_files(root: str = "pipeline.synthetic.clips") -> tuple[Path, ...]:
    """Every file of this package that module ``root`` imports, followed through, with the
    packages' ``__init__`` files on the way."""
    seen: dict[str, Path] = {}
    todo = [root]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = _module_file(name)
        if path is None:
            continue
        seen[name] = path
        parents = name.split(".")
        todo.extend(".".join(parents[:i]) for i in range(1, len(parents)))
        todo.extend(_imports(name, path))
    return tuple(sorted(set(seen.values())))


@cache
def _environment() -> str:
    import cv2
    import numpy as np

    try:
        import av
        av_version = av.__version__
    except ImportError:
        av_version = "none"
    digest = hashlib.sha256()
    for path in source_files():
        digest.update(path.relative_to(_PACKAGE).as_posix().encode())
        digest.update(path.read_bytes())
    return f"{digest.hexdigest()} numpy {np.__version__} cv2 {cv2.__version__} av {av_version}"


def key(*parts: object) -> str:
    """The cache key of a trial made from ``parts`` (their reprs) by this renderer."""
    text = "\n".join([_environment(), *map(repr, parts)])
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def fetch(name: str, into: Path) -> bool:
    """Copy the cached trial ``name`` (a key) into folder ``into``; ``False`` if none is kept."""
    root = folder()
    entry = root / name if root else None
    if entry is None or not entry.is_dir():
        return False
    for item in entry.iterdir():
        if item.is_dir():
            shutil.copytree(item, into / item.name)
        else:
            shutil.copy2(item, into / item.name)
    return True


def store(name: str, made: Path, names: list[str]) -> None:
    """Keep the files ``names`` of folder ``made`` as the trial ``name`` (a key). The entry is
    copied under a private name and renamed into place, so a reader never sees half of it; a
    second writer of the same key leaves the first's."""
    root = folder()
    if root is None:
        return
    root.mkdir(parents=True, exist_ok=True)
    partial = root / f".{name}.{os.getpid()}"
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir()
    for item in names:
        source = made / item
        if source.is_dir():
            shutil.copytree(source, partial / item)
        else:
            shutil.copy2(source, partial / item)
    try:
        partial.rename(root / name)
    except OSError:                                   # kept by another writer meanwhile
        shutil.rmtree(partial, ignore_errors=True)
