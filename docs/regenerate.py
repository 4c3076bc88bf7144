"""Regenerate every table, quoted number and figure in docs/ from the code.

    python docs/regenerate.py                 # everything (the uncut-wake study takes most of it)
    python docs/regenerate.py --quick         # all but that long study (about 10 minutes)
    python docs/regenerate.py --check         # compare the checked blocks with the code, write nothing
    python docs/regenerate.py --only onset_sweep work_per_cycle
    python docs/regenerate.py --list
    python docs/regenerate.py --saved-test --retest hard --only targets   # one tier's runs changed

The Markdown files hold each generated block between ``<!-- generated: NAME -->`` and
``<!-- end: NAME -->``; only those lines are rewritten. Blocks are of three kinds:

* ``checked``: deterministic results; ``--check`` (and the slow test tests/test_docs.py) recompute
  them and fail on any difference in a printed digit;
* ``long``: deterministic too, but the studies take tens of minutes (``--check --long`` includes them);
* ``measured``: timings of this machine; regenerated, never compared (no two runs agree).

Figures are written (PNG and PDF) when their blocks are regenerated, never in ``--check``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# the regenerator lives in docs/regen/, imported as docs.regen.NAME; the benchmark scripts' tables
# are reused there, imported as benchmarks.NAME
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from docs.regen import control, validation  # noqa: E402
from docs.regen.engine import FIGURES, KINDS, TIER_NAMES, Block, Run, check, read_block, write_block  # noqa: E402
from flutter_env.progress import duration  # noqa: E402

__all__ = ["BLOCKS", "KINDS", "Block", "Run", "check", "read_block", "write_block", "main"]

BLOCKS: list[Block] = [*validation.BLOCKS, *control.BLOCKS]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python docs/regenerate.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--check", action="store_true", help="compare the checked blocks; write nothing")
    parser.add_argument("--long", action="store_true", help="with --check: the long studies too")
    parser.add_argument("--quick", action="store_true", help="skip the long studies")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="only these blocks")
    parser.add_argument("--list", action="store_true", help="list the blocks and their kinds")
    parser.add_argument(
        "--saved-test", action="store_true",
        help="take the test split's result from docs/figures/evaluation.json (the last run's, e.g. when its "
        "figures failed after the hour of evaluation) and draw its figures again; test_time is then left as it is",
    )  # fmt: skip
    parser.add_argument(
        "--retest", nargs="+", metavar="TIER", choices=TIER_NAMES,
        help="with --saved-test: evaluate these tiers' test split afresh (their training runs changed) and put "
        "them in the saved result in place of theirs",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.retest and not args.saved_test:
        parser.error("--retest re-evaluates tiers of the saved test result: give --saved-test too")
    names = {b.name for b in BLOCKS}
    unknown = sorted(set(args.only or ()) - names)
    if unknown:
        parser.error(f"unknown block(s) {', '.join(unknown)}; choose from {', '.join(sorted(names))}")
    if args.list:
        for b in BLOCKS:
            print(f"{b.name:18s} {b.kind:9s} {b.document}")
        return 0
    chosen = [b for b in BLOCKS if args.only is None or b.name in args.only]
    if args.check:
        kinds = ("checked", "long") if args.long else ("checked",)
        chosen = [b for b in chosen if b.kind in kinds]
        differences = check(chosen)
        print("\n".join(differences) or f"{len(chosen)} blocks match the code")
        return 1 if differences else 0
    if args.quick:
        chosen = [b for b in chosen if b.kind != "long"]
    if args.saved_test:
        if not (FIGURES / "evaluation.json").exists():
            parser.error("--saved-test: no docs/figures/evaluation.json; run the test split first (without it)")
        chosen = [b for b in chosen if b.name != "test_time"]
    run = Run(figures=True, saved_test=args.saved_test, retest=tuple(args.retest or ()))
    start = time.perf_counter()
    for i, block in enumerate(chosen, 1):
        began = time.perf_counter()
        write_block(block, block.make(run))
        print(
            f"[{i}/{len(chosen)}] {block.document}: {block.name} ({duration(time.perf_counter() - began)})", flush=True
        )
    print(f"regenerated {len(chosen)} blocks in {duration(time.perf_counter() - start)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
