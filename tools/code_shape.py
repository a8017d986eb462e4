"""The shape of the code: the longest functions and the widest signatures in src/mpsflow.

    python tools/code_shape.py [--top 10] [--json FILE]

Counts the lines of each function (its definition to its last line, docstring included) and its
parameters (self and cls left out). For the closing notes of refactors: run it before and after.
"""

from __future__ import annotations

import argparse
import ast
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "mpsflow"


def functions():
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = node.args
                names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
                names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
                params = [n for n in names if n not in ("self", "cls")]
                yield {"function": f"{path.relative_to(SRC).as_posix()}:{node.name}",
                       "lines": node.end_lineno - node.lineno + 1, "params": len(params)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--json")
    a = ap.parse_args()
    fs = list(functions())
    longest = sorted(fs, key=lambda f: -f["lines"])[: a.top]
    widest = sorted(fs, key=lambda f: -f["params"])[: a.top]
    print("longest functions (lines):")
    for f in longest:
        print(f"  {f['lines']:4d}  {f['function']}")
    print("widest signatures (parameters):")
    for f in widest:
        print(f"  {f['params']:4d}  {f['function']}")
    if a.json:
        Path(a.json).write_text(json.dumps({"longest": longest, "widest": widest}, indent=1) + "\n")


if __name__ == "__main__":
    main()
