"""The regenerator's engine: the blocks, the computations they share (each done once per
regeneration), the Markdown markers, and the formats several documents use."""

from __future__ import annotations

import functools
import re
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from flutter_env import Plate
from flutter_env.onset_results import OnsetSweep

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
FIGURES = DOCS / "figures"

KINDS = ("checked", "long", "measured")
# The onset sweep of the figures and the table's first four rows, and the further heights of the
# table (the paper's Fig. 11 range).
FIGURE_HEIGHTS = (None, 1.0, 0.5, 0.25)
MORE_HEIGHTS = (2.0, 1.5, 0.75)
TRAINING = DOCS / "training"  # the training runs behind the learned controllers: TIER-ALGORITHM-SEED/
# RLlib's training runs (python -m agents.rllib), TIER-rllib_ppo-SEED/, beside the SB3 runs they are
# compared with, the main job's (python train.py --seed S), TIER-ppo-SEED/
RLLIB = DOCS / "rllib"
TIER_NAMES = ("ideal", "realistic", "disturbed", "hard")
BASELINES = ("open_loop", "velocity_feedback", "lqg", "gain_scheduled_lqg")
MACHINE = "the 2-core development machine"


@dataclass(frozen=True)
class Block:
    """One generated block: its name in the Markdown, the file, its kind and what makes its text."""

    name: str
    document: str
    kind: str
    make: Callable[[Run], str]


class Run:
    """Shared computations of one regeneration, each done once; ``figures`` says whether the
    blocks that have figures also write them."""

    def __init__(
        self, figures: bool, out: Path = FIGURES, saved_test: bool = False, retest: tuple[str, ...] = ()
    ) -> None:
        if retest and not saved_test:
            raise ValueError("Run: retest re-evaluates tiers of the saved test result; it needs saved_test")
        self.figures, self.out, self.saved_test, self.retest = figures, out, saved_test, tuple(retest)
        self.timings: dict[str, tuple[float, str]] = {}  # split -> (seconds, load) of the benchmark runs

    @functools.cached_property
    def onset(self) -> OnsetSweep:
        from flutter_env.stability import SweepSettings, onset_sweep

        result = onset_sweep(Plate(), list(FIGURE_HEIGHTS), SweepSettings())
        if self.figures:
            from flutter_env import cli
            from flutter_env.onset import CONVENTIONS
            from flutter_env.onset_figures import onset_figure_data
            from flutter_env.plots import onset_figures

            saved = {**result.to_dict(), "conventions": CONVENTIONS}
            (self.out / "onset.json").write_text(cli.to_json(saved, indent=2))
            data = onset_figure_data(result)
            data.save(self.out / "onset_figures.npz")  # to redraw from (not committed: it holds whole histories)
            onset_figures(result, data, self.out)
        return result

    @functools.cached_property
    def more_onset(self) -> OnsetSweep:
        from flutter_env.stability import SweepSettings, onset_sweep

        return onset_sweep(Plate(), list(MORE_HEIGHTS), SweepSettings())

    @functools.cached_property
    def evaluation(self):
        """The benchmark's validation split on every tier (what the checked blocks show)."""
        return self._evaluate("validation", [])

    @functools.cached_property
    def test_evaluation(self):
        """The test split for every training run of docs/training (each seed a controller, grouped
        per algorithm), with the stability searches of the baselines and the runs each tier
        releases, and the figures (the long blocks)."""
        from agents.release import runs_of

        if self.saved_test:  # the last run's result, its figures drawn again (its time is not measured)
            from agents.benchmark import BenchmarkResult
            from agents.evaluate import tier_controllers
            from agents.figures import evaluation_figures

            result = BenchmarkResult.load(self.out / "evaluation.json").reaggregated()  # by the present code
            if self.retest:  # these tiers' runs changed: their test split afresh, in place of the saved
                result = result.with_tiers_of(self._evaluate("test", self._test_options(self.retest), keep=False))
                (self.out / "evaluation.json").write_text(result.to_json(indent=2))
            policies = {tier: runs_of(TRAINING, tier) for tier in result.tiers}
            if self.figures:
                evaluation_figures(result, tier_controllers(list(result.tiers), policies), self.out)
            return result
        tiers = [tier for tier in TIER_NAMES if runs_of(TRAINING, tier)]
        return self._evaluate("test", [*self._test_options(tiers), *(["--plots"] if self.figures else [])])

    @staticmethod
    def _test_options(tiers) -> list[str]:
        """The test split's evaluation of ``tiers``: every training run of docs/training, the
        stability searches of the baselines and of the runs each tier releases."""
        from agents.release import run_name, runs_of, select

        runs = [str(run) for tier in tiers for run in runs_of(TRAINING, tier)]
        released = [f"{tier}:{run_name(select(TRAINING, tier))}" for tier in tiers]
        return ["--tiers", *tiers, "--policy", *runs, "--envelope", "--envelope-for", *BASELINES, *released]

    def _evaluate(self, split: str, options: list[str], keep: bool = True):
        """The benchmark run ``python -m agents.evaluate --split SPLIT OPTIONS``, timed; written to
        docs/figures where it draws figures and ``keep``, else to a scratch folder."""
        from agents.benchmark import BenchmarkResult
        from agents.evaluate import main as evaluate

        kept = self.figures and options and keep
        out = self.out if kept else Path(tempfile.mkdtemp(prefix="flutter-env-docs-"))
        load, began = load_average(), time.perf_counter()
        evaluate(["--split", split, "--out", str(out), *options])
        self.timings[split] = (time.perf_counter() - began, load)
        return BenchmarkResult.load(out / "evaluation.json")


def share(x: float, digits: int = 1) -> str:
    """A fraction as an unsigned percentage, ``"99.7 %"``."""
    return f"{100 * x:.{digits}f} %"


def load_average() -> str:
    import os

    one, five, _ = os.getloadavg()
    return f"{os.cpu_count()} cores, load average {one:.1f} over the minute before"


def _pattern(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- generated: {name} -->\n)(.*?)(\n<!-- end: {name} -->)", re.S)


def read_block(block: Block, docs: Path = DOCS) -> str:
    """The text of ``block`` as it stands in its document; a missing marker is an error."""
    text = (docs / block.document).read_text()
    match = _pattern(block.name).search(text)
    if match is None:
        raise ValueError(f"{block.document}: no '<!-- generated: {block.name} -->' ... '<!-- end: {block.name} -->'")
    return match.group(2)


def write_block(block: Block, content: str, docs: Path = DOCS) -> None:
    path = docs / block.document
    text = path.read_text()
    read_block(block, docs)
    path.write_text(_pattern(block.name).sub(lambda m: m.group(1) + content + m.group(3), text, count=1))


# A decimal number as the blocks print it (signs stay in the text around it).
_DECIMAL = re.compile(r"(\d+\.\d+)")


def same_up_to_the_last_digit(found: str, expected: str) -> bool:
    """Whether two texts are the same but for decimals one unit apart in their last printed digit.

    A result can differ in its last bits between machines (their maths libraries) and between
    processes, and a value that lies on a rounding boundary then prints one unit apart in its last
    digit; every other character, and every number's count of decimals, must match.
    """
    a, b = _DECIMAL.split(found), _DECIMAL.split(expected)
    if len(a) != len(b) or a[::2] != b[::2]:  # the text between the numbers
        return False
    for x, y in zip(a[1::2], b[1::2]):
        decimals = len(x.split(".")[1])
        if len(y.split(".")[1]) != decimals or abs(float(x) - float(y)) > 1.5 * 10.0**-decimals:
            return False
    return True


def check(blocks: list[Block], run: Run | None = None) -> list[str]:
    """Recompute ``blocks`` and return a description of each that differs from its document by
    more than :func:`same_up_to_the_last_digit` allows."""
    run = run or Run(figures=False)
    differences = []
    for block in blocks:
        expected, found = block.make(run), read_block(block)
        if not same_up_to_the_last_digit(found, expected):
            lines = [
                f"  docs: {a}\n  code: {b}" for a, b in zip(found.splitlines(), expected.splitlines()) if a != b
            ] or ["  (lines added or removed)"]
            differences.append(f"{block.document} block {block.name!r} differs from the code:\n" + "\n".join(lines))
    return differences
