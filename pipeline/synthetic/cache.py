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
import tempfile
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


LIBRARIES = ("numpy", "scipy", "pandas", "opencv-python-headless", "av", "tifffile")
"""The libraries whose versions a rendered trial depends on (its frames, encoding, motion and
truth tables)."""


@cache
def _environment() -> str:
    from importlib.metadata import PackageNotFoundError, version

    def installed(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "none"

    digest = hashlib.sha256()
    for path in source_files():
        digest.update(path.relative_to(_PACKAGE).as_posix().encode())
        digest.update(path.read_bytes())
    return " ".join([digest.hexdigest(), *(f"{n} {installed(n)}" for n in LIBRARIES)])


def key(*parts: object) -> str | None:
    """The cache key of a trial made from ``parts`` (their reprs) by this renderer (``None``
    when no cache folder is set)."""
    if folder() is None:
        return None
    text = "\n".join([_environment(), *map(repr, parts)])
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def fetch(name: str | None, into: Path) -> bool:
    """Copy the cached trial ``name`` (a key) into folder ``into``; ``False`` if none is kept
    (or it cannot be read: the trial is then rendered)."""
    root = folder()
    entry = root / name if root and name else None
    if entry is None or not entry.is_dir():
        return False
    try:
        for item in entry.iterdir():
            if item.is_dir():
                shutil.copytree(item, into / item.name)
            else:
                shutil.copy2(item, into / item.name)
    except OSError:
        for item in into.iterdir():                   # a partial copy: render instead
            if item.is_dir():
                shutil.rmtree(item)
            else:
                item.unlink()
        return False
    return True


def store(name: str | None, made: Path, names: list[str]) -> None:
    """Keep the files ``names`` of folder ``made`` as the trial ``name`` (a key). The entry is
    copied under a private name and renamed into place, so a reader never sees half of it; a
    second writer of the same key leaves the first's; a cache that cannot be written is left
    as it is (the trial was rendered)."""
    root = folder()
    if root is None or name is None:
        return
    partial = None
    try:
        root.mkdir(parents=True, exist_ok=True)
        partial = Path(tempfile.mkdtemp(dir=root, prefix=f".{name}."))
        for item in names:
            source = made / item
            if source.is_dir():
                shutil.copytree(source, partial / item)
            else:
                shutil.copy2(source, partial / item)
        partial.rename(root / name)
    except OSError:            # kept by another writer meanwhile, or no room: not kept
        if partial is not None:
            shutil.rmtree(partial, ignore_errors=True)
