"""A newcomer's first hour, timed: install, the main job, the tests, the benchmark and the onset
sweep, in a fresh clone with empty caches (numba's and the LCO starts'), then warm.

    python benchmarks/newcomer.py                    # clones this checkout into a temporary folder
    python benchmarks/newcomer.py --skip-install     # reuse this checkout's .venv in the clone

    python benchmarks/newcomer.py --skip-install --only main   # re-time one command (a key of COMMANDS)

Each command runs as the README gives it; the wall time of each, cold (first run) and warm (right
after), with the date and the machine's load average over the command, go to ``--out`` (default
``docs/figures/newcomer.json``; with ``--only`` the other commands' records are kept), which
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
    "main": ("main job (python train.py)", ["train.py"]),
    "tests": ("tests (python -m pytest)", ["-m", "pytest", "-q"]),
    "evaluate": ("benchmark (python -m agents.evaluate)", ["-m", "agents.evaluate"]),
    "onset": (
        "onset sweep with figures",
        ["-m", "flutter_env.onset", "--heights", "inf", "1", "0.5", "0.25", "--plots"],
    ),
}
INSTALL = 'python3 -m venv .venv && . .venv/bin/activate && pip install torch==2.13.0 && pip install -e ".[test]"'


def _run(command: list[str] | str, cwd: Path, env: dict, log) -> tuple[float, float]:
    """The wall time of ``command`` (s) and the machine's mean load average while it ran."""
    began = time.perf_counter()
    shell = isinstance(command, str)
    process = subprocess.Popen(command, cwd=cwd, env=env, shell=shell, stdout=log, stderr=subprocess.STDOUT,
                               executable="/bin/bash" if shell else None)  # fmt: skip
    loads = []
    while process.poll() is None:
        loads.append(os.getloadavg()[0])
        time.sleep(LOAD_SAMPLE_S)
    if process.returncode != 0:
        raise SystemExit(f"newcomer.py: {command} failed (exit {process.returncode}); see the log")
    return time.perf_counter() - began, sum(loads) / max(len(loads), 1)


# how often the load average is read while a command runs (s): a few hundred samples per command
LOAD_SAMPLE_S = 2.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--skip-install", action="store_true", help="use this checkout's .venv, do not install")
    parser.add_argument("--only", nargs="+", choices=list(COMMANDS), help="time only these commands")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "newcomer.json")
    args = parser.parse_args(argv)
    if args.only and not args.skip_install:
        parser.error("--only re-times commands in an installed checkout: add --skip-install")
    work = Path(tempfile.mkdtemp(prefix="flutter-env-newcomer-"))
    clone = work / "flutter_env"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    caches = {"NUMBA_CACHE_DIR": str(work / "numba"), "FLUTTER_ENV_CACHE": str(work / "lco")}
    env = {**os.environ, **caches, "PYTHONUNBUFFERED": "1"}
    record = json.loads(args.out.read_text()) if args.only and args.out.exists() else {"timings": {}}
    record.update(cores=os.cpu_count(), python=sys.version.split()[0], pip_cache="warm (the machine's own)")
    timings = record["timings"]
    with (work / "newcomer.log").open("w") as log:
        print(f"newcomer.py: a fresh clone in {clone}; log in {work / 'newcomer.log'}", flush=True)
        if args.skip_install:
            python = str(ROOT / ".venv" / "bin" / "python")
        else:
            seconds, load = _run(INSTALL, clone, env, log)
            timings["install"] = {"cold": seconds, "load": {"cold": load}, "date": time.strftime("%Y-%m-%d")}
            python = str(clone / ".venv" / "bin" / "python")
            print(f"  install: {seconds:.0f} s", flush=True)
        for key, (name, command) in COMMANDS.items():
            if args.only and key not in args.only:
                continue
            timings[name] = {"date": time.strftime("%Y-%m-%d"), "load": {}}
            for state in ("cold", "warm"):
                timings[name][state], timings[name]["load"][state] = _run([python, *command], clone, env, log)
                print(f"  {name}, {state}: {timings[name][state]:.0f} s", flush=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
