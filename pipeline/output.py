"""Writing outputs so that a failed run never leaves, or destroys, results.

Outputs are written into a hidden staging folder beside their destination and moved into place
only when everything was written.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

__all__ = ["staged_dir", "staged_files"]


@contextlib.contextmanager
def staged_dir(final: Path) -> Iterator[Path]:
    """Yield a staging folder that replaces ``final`` as a whole on success.

    On an exception the staging folder is removed and ``final`` is left as it was.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-", dir=final.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=final.parent))
        os.replace(final, old / final.name)
    os.replace(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def staged_files(directory: Path) -> Iterator[Path]:
    """Yield a staging folder whose files are moved into ``directory`` on success.

    Other files already in ``directory`` are kept; files (and folders) of the same name are
    replaced.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=directory))
    try:
        yield tmp
        for item in sorted(tmp.iterdir()):
            dest = directory / item.name
            if dest.is_dir() and not dest.is_symlink():
                os.replace(dest, tmp / f".old-{item.name}")
            os.replace(item, dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
