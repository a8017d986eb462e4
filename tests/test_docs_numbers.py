"""The README's, docs/notes/status.md's and docs/performance.md's numbers are the report's and the
benchmarks': their generated blocks equal what tools/docs_numbers.py writes from the committed
docs/validation/report.json and benchmarks/results/*.json."""

import subprocess
import sys

from conftest import ROOT


def test_generated_blocks_match_their_sources():
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "docs_numbers.py"), "--check"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_typed_number_is_caught(tmp_path, monkeypatch):
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import docs_numbers
    finally:
        sys.path.pop(0)
    readme = tmp_path / "status.md"
    text = (ROOT / "docs" / "notes" / "status.md").read_text()
    body = docs_numbers.readme_status()
    assert body and body in text
    first_number = next(tok for tok in body.split() if tok[:1].isdigit())
    readme.write_text(text.replace(body, body.replace(first_number, first_number + "1", 1)))
    monkeypatch.setattr(docs_numbers, "BLOCKS", {readme: {"status": docs_numbers.readme_status}})
    assert docs_numbers.main(["--check"]) == 1
    assert docs_numbers.main([]) == 0 and readme.read_text() == text
