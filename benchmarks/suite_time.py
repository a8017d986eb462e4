"""Time the README's test command (its second quick-start command) from a clean clone in a fresh
virtual environment, as a new user runs it: the install, then the suite.

    python benchmarks/suite_time.py [--json benchmarks/results/suite_time.json]

Clones HEAD into a temporary folder, makes a venv there, runs the command verbatim with a cold
Numba cache of its own (its pytest tally read from the last line) and records both times, for the
README (tools/docs_numbers.py).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def readme_test_command() -> str:
    """The second line of the README's quick-start bash block."""
    text = (ROOT / "README.md").read_text()
    block = text[text.index("## Quick start"):].split("```bash\n", 1)[1].split("```", 1)[0]
    return block.strip().splitlines()[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=str(HERE / "results" / "suite_time.json"))
    a = ap.parse_args()
    command = readme_test_command()
    install, _, test = command.partition(" && ")
    sys.path.insert(0, str(ROOT / "src"))
    from mpsflow.runner import git_commit, machine_info

    with tempfile.TemporaryDirectory() as tmp:
        clone = Path(tmp) / "clone"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        subprocess.run([sys.executable, "-m", "venv", str(Path(tmp) / "venv")], check=True)
        # a cold kernel cache of its own, as a new user's first run has
        env_cmd = f"source {tmp}/venv/bin/activate && export NUMBA_CACHE_DIR={tmp}/numba && cd {clone} && "
        times = {}
        for name, cmd in (("install", install), ("tests", test)):
            t0 = time.perf_counter()
            r = subprocess.run(["bash", "-c", env_cmd + cmd], capture_output=True, text=True)
            times[name] = time.perf_counter() - t0
            if r.returncode != 0 and name == "install":
                sys.exit(f"{cmd} failed ({r.returncode}):\n{r.stdout[-3000:]}{r.stderr[-3000:]}")
        # the tally as pytest closes it (a failing suite is recorded as it is, with its exit code)
        tally = next((ln.strip("= ") for ln in reversed(r.stdout.splitlines()) if re.search(r"\d+ (passed|failed)", ln)), "")
        tally = re.sub(r" in [\d.]+s.*$", "", tally)
    doc = {"benchmark": "suite_time", "command": "python benchmarks/suite_time.py " + " ".join(sys.argv[1:]),
           "readme_command": command, "date": time.strftime("%Y-%m-%d"), "commit": git_commit(),
           "machine": machine_info(), "install_seconds": times["install"], "test_seconds": times["tests"],
           "tally": tally, "exit_code": r.returncode, "numba_cache": "cold (a folder of its own)"}
    Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    print(f"install {times['install']:.0f} s, tests {times['tests'] / 60:.1f} minutes ({tally}); wrote {a.json}")


if __name__ == "__main__":
    main()
