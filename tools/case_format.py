"""Rewrite the key table of docs/case-format.md from the schema (config.describe_schema).

    python tools/case_format.py

The page's prose stays; the table between the prose and the end of the table is replaced.
tests/test_config.py checks that the page holds the schema's table.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    sys.path.insert(0, str(ROOT / "src"))
    from mpsflow.config import describe_schema

    page = ROOT / "docs" / "case-format.md"
    lines = page.read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("| key |"))
    end = start
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    page.write_text("\n".join(lines[:start] + describe_schema().splitlines() + lines[end:]) + "\n")
    print(f"wrote {page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
