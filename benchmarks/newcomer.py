"""A newcomer's first hour, timed: install, the main job, the tests, the benchmark and the onset
sweep, in a fresh clone with empty caches (numba's and the LCO starts'), then warm.

    python benchmarks/newcomer.py                    # clones this checkout into a temporary folder
    python benchmarks/newcomer.py --skip-install     # reuse this checkout's .venv in the clone

Each command runs as the README gives it; the wall time of each, cold (first run) and warm (right
after), and the machine's load go to ``--out`` (default ``docs/figures/newcomer.json``), which
``docs/regenerate.py`` turns into the docs' timing table. Progress: one line per command.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# The README's commands, in the order a newcomer runs them (the install is timed apart).
COMMANDS = {
    "main job (python train.py)": ["train.py"],
    "tests (python -m pytest)": ["-m", "pytest", "-q"],
    "benchmark (python -m agents.evaluate)": ["-m", "agents.evaluate"],
    "onset sweep with figures": ["-m", "flutter_env.onset", "--heights", "inf", "1", "0.5", "0.25", "--plots"],
}
INSTALL = 'python3 -m venv .venv && . .venv/bin/activate && pip install torch==2.13.0 && pip install -e ".[test]"'


def _run(command: list[str] | str, cwd: Path, env: dict, log) -> float:
    began = time.perf_counter()
    shell = isinstance(command, str)
    done = subprocess.run(command, cwd=cwd, env=env, shell=shell, stdout=log, stderr=subprocess.STDOUT,
                          executable="/bin/bash" if shell else None)  # fmt: skip
    if done.returncode != 0:
        raise SystemExit(f"newcomer.py: {command} failed (exit {done.returncode}); see the log")
    return time.perf_counter() - began


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--skip-install", action="store_true", help="use this checkout's .venv, do not install")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "newcomer.json")
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="flutter-env-newcomer-"))
    clone = work / "flutter_env"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    caches = {"NUMBA_CACHE_DIR": str(work / "numba"), "FLUTTER_ENV_CACHE": str(work / "lco")}
    env = {**os.environ, **caches, "PYTHONUNBUFFERED": "1"}
    timings: dict[str, dict[str, float]] = {}
    with (work / "newcomer.log").open("w") as log:
        print(f"newcomer.py: a fresh clone in {clone}; log in {work / 'newcomer.log'}", flush=True)
        if args.skip_install:
            python = str(ROOT / ".venv" / "bin" / "python")
        else:
            timings["install"] = {"cold": _run(INSTALL, clone, env, log)}
            python = str(clone / ".venv" / "bin" / "python")
            print(f"  install: {timings['install']['cold']:.0f} s", flush=True)
        for name, command in COMMANDS.items():
            timings[name] = {}
            for state in ("cold", "warm"):
                timings[name][state] = _run([python, *command], clone, env, log)
                print(f"  {name}, {state}: {timings[name][state]:.0f} s", flush=True)
    one, _, _ = os.getloadavg()
    record = {"date": time.strftime("%Y-%m-%d"), "cores": os.cpu_count(), "load_after": one, "timings": timings,
              "pip_cache": "warm (the machine's own)", "python": sys.version.split()[0]}  # fmt: skip
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
