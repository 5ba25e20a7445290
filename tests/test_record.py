"""``docs/measured.md`` is written by the benchmarks (``--record``): one section per command,
replaced when the command runs again, the others kept."""

import datetime
import importlib.util
from pathlib import Path

RECORD = Path(__file__).resolve().parents[1] / "benchmarks" / "_record.py"
spec = importlib.util.spec_from_file_location("_record", RECORD)
_record = importlib.util.module_from_spec(spec)
spec.loader.exec_module(_record)


def test_a_command_replaces_its_own_section_and_keeps_the_others(tmp_path):
    doc = tmp_path / "docs" / "measured.md"
    day = datetime.date(2026, 1, 2)
    _record.write("python benchmarks/a.py", "a: 1.0\n", doc, when=day)
    _record.write("python benchmarks/b.py --only x", "b: 2.0\n", doc, when=day)
    _record.write("python benchmarks/a.py", "a: 3.0\n", doc, when=day)
    text = doc.read_text()
    assert text.startswith("# Measured figures")
    assert "a: 3.0" in text and "a: 1.0" not in text and "b: 2.0" in text
    assert text.count("## `python benchmarks/a.py`") == 1
    assert text.index("benchmarks/a.py") < text.index("benchmarks/b.py")   # kept in place
    assert "2026-01-02" in text and not list(doc.parent.glob("*.tmp"))


def test_record_tees_the_output_and_strips_its_flag(tmp_path, monkeypatch, capsys):
    doc = tmp_path / "measured.md"
    monkeypatch.setattr(_record, "DOC", doc)
    script = tmp_path / "benchmarks" / "demo.py"
    monkeypatch.setattr("sys.argv", [str(script), "--n", "3", "--record"])
    seen = []

    def main():
        import sys
        seen.append(sys.argv[1:])
        print("ratio 2.50")

    _record.record(main)
    assert seen == [["--n", "3"]]
    assert "ratio 2.50" in capsys.readouterr().out
    assert "## `python benchmarks/demo.py --n 3`" in doc.read_text()
    assert "ratio 2.50" in doc.read_text()
