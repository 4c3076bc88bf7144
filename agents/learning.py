"""Learning curves: the validation split's score against environment steps, from training logs.

``train.py`` writes a line to ``OUT/train.log`` at every validation (:mod:`agents.selection`);
:func:`validation_curve` reads them back, and :func:`learning_figure` draws, per tier and
algorithm, the mean validation score over training seeds with its 95 % interval (Student's t
over the seeds) against the steps, beside the gain-scheduled LQG's score on the same cases.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from agents.selection import Validation

__all__ = ["validation_curve", "curves_by_run", "mean_curve", "learning_figure", "LINE", "SCORE_VIEW"]

# The scores shown: from below the open loop's 0 to perfect regulation's 1 (a few seeds' t interval
# can be far wider in the first validations).
SCORE_VIEW = (-0.2, 1.0)

LINE = re.compile(
    r"\[validation\] (?P<steps>[\d,]+) steps, [\d.]+ s: (?P<successes>\d+)/(?P<episodes>\d+) succeed, "
    r"(?P<ended>\d+) ended early, mean score (?P<score>-?[\d.]+)"
)


def validation_curve(log: str | Path) -> list[Validation]:
    """The validations a training log records, in order."""
    found = []
    for match in LINE.finditer(Path(log).read_text()):
        found.append(Validation(int(match["steps"].replace(",", "")), int(match["successes"]),
                                int(match["episodes"]), int(match["ended"]), float(match["score"])))  # fmt: skip
    return found


def curves_by_run(folder: str | Path) -> dict[tuple[str, str], dict[int, list[Validation]]]:
    """The training logs of the runs ``folder/TIER-ALGORITHM-SEED/train.log``, in the tiers'
    order: (tier, algorithm) -> seed -> curve."""
    from flutter_env.envs.tiers import TIERS

    runs: dict[tuple[str, str], dict[int, list[Validation]]] = {}
    logs = sorted(Path(folder).glob("*-*-*/train.log"), key=lambda p: (list(TIERS).index(p.parent.name.split("-")[0]),
                                                                        p.parent.name))  # fmt: skip
    for log in logs:
        tier, algorithm, seed = log.parent.name.rsplit("-", 2)
        runs.setdefault((tier, algorithm), {})[int(seed)] = validation_curve(log)
    return runs


def mean_curve(curves: dict[int, list[Validation]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps, mean score over the seeds and the 95 % half-width (t over the seeds; 0 for one seed),
    at the steps every seed reached."""
    from scipy.stats import t

    steps = sorted(set.intersection(*({v.steps for v in curve} for curve in curves.values())))
    scores = np.array([[next(v.mean_score for v in curve if v.steps == s) for s in steps] for curve in curves.values()])
    n = scores.shape[0]
    half = t.ppf(0.975, n - 1) * scores.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros(len(steps))
    return np.array(steps), scores.mean(axis=0), half


def learning_figure(runs: dict, references: dict[str, float], path: Path) -> Path:
    """Per tier, every algorithm's :func:`mean_curve` and the reference's validation score."""
    from agents.baselines import label
    from agents.figures import COLOURS
    from flutter_env.plots import PAGE_WIDTH, figure, figure_legend, panel_handles, save

    tiers = list(dict.fromkeys(tier for tier, _ in runs))
    fig, axes = figure(PAGE_WIDTH, 2.6, 1, len(tiers), sharey=True)
    for ax, tier in zip(axes[0], tiers):
        for (_, algorithm), curves in ((key, c) for key, c in runs.items() if key[0] == tier):
            steps, mean, half = mean_curve(curves)
            colour = COLOURS.get(algorithm, "C7")  # each algorithm's colour of every other figure
            ax.plot(steps / 1e6, mean, color=colour, lw=1.0, marker="o", ms=2.5, label=label(algorithm))
            ax.fill_between(steps / 1e6, mean - half, mean + half, color=colour, alpha=0.2, lw=0)
        if tier in references:
            ax.axhline(references[tier], color="black", ls="--", lw=0.8, label="gain-scheduled LQG")
        ax.set(title=f"{tier} tier", ylim=SCORE_VIEW)
    fig.supxlabel("environment steps (millions)", fontsize=8)  # once: four panels' labels would not fit
    axes[0, 0].set_ylabel("mean validation score\n(band: 95 % over training seeds)")
    figure_legend(fig, *panel_handles(axes))
    save(fig, path)
    return path
