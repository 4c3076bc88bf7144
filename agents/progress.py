"""Progress of training, in a terminal and in a log file alike: an SB3 callback, and the lines of a
run's log."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from flutter_env.progress import Progress

__all__ = ["ProgressCallback", "Log"]


class ProgressCallback(BaseCallback):
    """Shows training steps out of ``total`` with their rate and the time left, through
    :class:`flutter_env.progress.Progress`: a live bar in a terminal, a line every
    ``interval`` seconds elsewhere (``nohup``, a batch job), and every line in ``log_file``.

    ``total`` is rounded up to whole rollouts (what an on-policy algorithm runs); the time left
    assumes all of it, so for training that may stop early (``at_most``) it is said to be at most
    that.
    """

    def __init__(
        self,
        total: int,
        log_file: str | Path | None = None,
        interval: float | None = None,
        desc: str = "training",
        at_most: bool = False,
    ) -> None:
        super().__init__()
        self.total, self.log_file, self.interval, self.desc = total, log_file, interval, desc
        self.at_most = at_most
        self._progress: Progress | None = None
        self._seen = 0

    def _on_training_start(self) -> None:
        extra: dict[str, Any] = {} if self.interval is None else {"interval": self.interval}
        # on-policy algorithms collect whole rollouts: the last one may run past ``total``
        rollout = getattr(self.model, "n_steps", 1) * self.model.n_envs
        total = math.ceil(self.total / rollout) * rollout
        self._progress = Progress(total, self.desc, unit="step", log_file=self.log_file, at_most=self.at_most, **extra)
        self._seen = self.num_timesteps

    def _on_step(self) -> bool:
        assert self._progress is not None, "SB3 starts training before its first step"
        self._progress.update(self.num_timesteps - self._seen)
        self._seen = self.num_timesteps
        return True

    def _on_training_end(self) -> None:
        if self._progress is not None:
            self._progress.close()
            self._progress = None


class Log:
    """Lines on stdout and, time-stamped, in a run's log file (``train.log``)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __call__(self, line: str) -> None:
        print(line, flush=True)
        with self.path.open("a") as handle:
            handle.write(time.strftime("%Y-%m-%d %H:%M:%S ") + line + "\n")
