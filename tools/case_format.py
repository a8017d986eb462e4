"""Rewrite the generated tables of docs/case-format.md: the keys (config.describe_schema) and the
pressure models (models.table).

    python tools/case_format.py

The page's prose stays; each table (the one that starts "| key | default |" and the one that
starts "| key | model |") is replaced. tests/test_config.py checks that the page holds both.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

MODELS_SECTION = """## The pressure models

Each pressure model is defined once, in the registry `src/mpsflow/models.py`: the key it is a
choice of, its equation in docs/method.md, its tier, what it needs and what it cannot run with.
The choices and tiers above, the kernels' dispatch and this table come from it. A stabiliser is a
key whose value switches its term on (true, or > 0).
"""


def replace_table(lines: list[str], head: str, table: str) -> list[str]:
    start = next(i for i, ln in enumerate(lines) if ln.startswith(head))
    end = start
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    return lines[:start] + table.splitlines() + lines[end:]


def main() -> int:
    sys.path.insert(0, str(ROOT / "src"))
    from mpsflow.config import describe_schema
    from mpsflow.models import table

    page = ROOT / "docs" / "case-format.md"
    lines = page.read_text().splitlines()
    lines = replace_table(lines, "| key | default |", describe_schema())
    if not any(ln.startswith("| key | model |") for ln in lines):
        lines += [""] + MODELS_SECTION.splitlines() + ["", "| key | model |"]
    lines = replace_table(lines, "| key | model |", table())
    page.write_text("\n".join(lines) + "\n")
    print(f"wrote {page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
