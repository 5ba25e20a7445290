"""``--record``: a benchmark writes what it printed into ``docs/measured.md``.

Every benchmark ends with ``record(main)``. Run with ``--record``, the benchmark prints as
usual and then puts its output into ``docs/measured.md`` under the command that printed it
(without ``--record``), replacing that command's earlier output there and keeping the other
commands' sections: the file holds the latest figures of each command, never hand-copied ones.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import os
import platform
import re
import sys
from pathlib import Path
from typing import Callable

DOC = Path(__file__).resolve().parents[1] / "docs" / "measured.md"
FLAG = "--record"
HEADER = """# Measured figures

Written by the benchmarks themselves: each section is the output of the command above it, run
with `--record` (`python benchmarks/NAME.py [ARGS] --record`), which replaces that command's
section and keeps the others. Speed figures are ratios measured side by side in one run on the
machine named; accuracy figures are errors against rendered or published truth.
"""


class _Tee(io.TextIOBase):
    def __init__(self, *streams) -> None:
        self.streams = streams

    def write(self, text: str) -> int:
        for s in self.streams:
            s.write(text)
        return len(text)

    def flush(self) -> None:
        for s in self.streams:
            s.flush()


def _markers(command: str) -> tuple[str, str]:
    return f"<!-- begin: {command} -->", f"<!-- end: {command} -->"


def section(command: str, output: str, when: datetime.date) -> str:
    """The section of ``docs/measured.md`` that holds ``output`` of ``command``."""
    begin, end = _markers(command)
    machine = f"{os.cpu_count()} cores, {platform.machine()}, Python {platform.python_version()}"
    return (f"{begin}\n## `{command}`\n\n{when.isoformat()}, {machine}:\n\n```text\n"
            f"{output.rstrip()}\n```\n{end}\n")


def write(command: str, output: str, doc: Path | None = None,
          when: datetime.date | None = None) -> None:
    """Put ``output`` under ``command`` in ``doc`` (default :data:`DOC`): in place of that
    command's section if it has one, else at the end."""
    doc = doc or DOC
    text = doc.read_text() if doc.exists() else HEADER
    new = section(command, output, when or datetime.date.today())
    begin, end = _markers(command)
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end) + "\n?", re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: new, text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + new
    doc.parent.mkdir(parents=True, exist_ok=True)
    tmp = doc.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(doc)


def record(main: Callable[[], None]) -> None:
    """Run a benchmark's ``main``; with ``--record`` among the arguments (taken out before
    ``main`` parses them), write what it printed into :data:`DOC` under its command."""
    recording = FLAG in sys.argv[1:]
    sys.argv = [sys.argv[0]] + [a for a in sys.argv[1:] if a != FLAG]
    if not recording:
        main()
        return
    command = " ".join(["python", f"benchmarks/{Path(sys.argv[0]).name}", *sys.argv[1:]])
    captured = io.StringIO()
    with contextlib.redirect_stdout(_Tee(sys.stdout, captured)):
        main()
    write(command, captured.getvalue())
    print(f"recorded in {DOC}: {command}")
