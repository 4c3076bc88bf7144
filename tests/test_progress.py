"""Progress lines off a terminal and in a log file; the shared JSON encoding."""

import io
import json
import math

import pytest

from flutter_env import cli
from flutter_env.progress import Progress, duration, track


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_lines_off_a_terminal_give_count_rate_and_time_left(tmp_path):
    stream, log = io.StringIO(), tmp_path / "run.log"
    with Progress(10, "sweep", unit="run", stream=stream, log_file=log, interval=1e-9) as progress:
        assert stream.getvalue().startswith("sweep: 0/10 runs (0%)")  # what runs, at once
        for _ in range(3):
            progress.update()
    lines = stream.getvalue().splitlines()
    assert lines[1].startswith("sweep: 1/10 runs (10%)") and "runs/s" in lines[1]
    assert "estimating" in lines[1] and "left" not in lines[1]  # too few runs for an honest estimate
    assert lines[-1].startswith("sweep: 3/10 runs (30%)") and "left" in lines[-1]
    assert len(lines) == 4  # the final line once: the last update already said it
    assert "\r" not in stream.getvalue()
    logged = log.read_text().splitlines()
    assert len(logged) == len(lines) and logged[-1].endswith(lines[-1])


def test_work_that_may_stop_early_says_its_time_left_is_at_most_that():
    stream = io.StringIO()
    with Progress(10, "training", stream=stream, interval=1e-9, at_most=True) as progress:
        progress.update(5)
    assert "at most" in stream.getvalue().splitlines()[1] and "about" not in stream.getvalue()


def test_a_terminal_gets_a_bar_and_the_log_file_still_gets_lines(tmp_path):
    stream, log = Terminal(), tmp_path / "run.log"
    items = list(track(range(5), 5, "cells", unit="cell", stream=stream, log_file=log, interval=1e-9))
    assert items == list(range(5))
    assert "\r" in stream.getvalue()  # tqdm's live bar
    assert "cells: 5/5 cells (100%)" in log.read_text()


def test_runs_done_before_they_are_counted_keep_their_time(tmp_path, monkeypatch):
    """A backend that returns every result at the end (Ray's, through joblib) must not show the
    runs as done in no time: the rate counts from when they began."""
    import time

    import joblib

    from flutter_env.clusters import run_all

    class AllAtTheEnd(joblib.Parallel):
        def __init__(self, n_jobs=None, return_as="list"):
            if return_as != "list":
                raise ValueError("return_as is not supported by this backend")
            super().__init__(n_jobs=1)

    monkeypatch.setattr(joblib, "Parallel", AllAtTheEnd)
    log = tmp_path / "run.log"
    assert run_all([joblib.delayed(time.sleep)(0.2) for _ in range(3)], log_file=log) == [None] * 3
    rate = float(log.read_text().split("runs (100%), ")[1].split(" runs/s")[0])
    assert rate < 3 / 0.6 * 1.01  # three runs that each slept 0.2 s


def test_no_line_but_the_first_before_the_interval():
    stream = io.StringIO()
    progress = Progress(None, "steps", stream=stream, interval=3600.0)
    progress.update(100)
    assert stream.getvalue().splitlines() == [stream.getvalue().splitlines()[0]]
    assert stream.getvalue().startswith("steps: 0 steps,")
    progress.close()
    assert stream.getvalue().splitlines()[-1].startswith("steps: 100 steps,")


@pytest.mark.parametrize("kwargs, message", [({"total": -1}, "total"), ({"total": 3, "interval": 0.0}, "interval")])
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Progress(desc="x", **kwargs)


def test_duration_reads_as_hours_minutes_seconds():
    assert [duration(x) for x in (42.2, 185, 3720)] == ["42 s", "3 min 05 s", "1 h 02 min"]


def test_json_has_no_infinity_or_nan():
    text = cli.to_json({"H": None, "rate": math.inf, "rows": [1.0, -math.inf, math.nan], "n": 3})
    assert "Infinity" not in text and "NaN" not in text
    assert json.loads(text) == {"H": None, "rate": None, "rows": [1.0, None, None], "n": 3}


def _after(seconds: float, value: int) -> int:
    import time

    time.sleep(seconds)
    return value


def test_runs_are_counted_as_they_finish_and_returned_in_order(monkeypatch):
    """A slow first run must not hold back the count of those finished after it, nor reorder the results."""
    import joblib

    import flutter_env.progress
    from flutter_env.clusters import parallel_backend, run_all

    counted = []
    track = flutter_env.progress.track

    def recording(results, *args, **kwargs):
        for done in track(results, *args, **kwargs):
            counted.append(done[1])
            yield done

    monkeypatch.setattr(flutter_env.progress, "track", recording)
    with parallel_backend("threading"):
        found = run_all([joblib.delayed(_after)(1.0 if i == 0 else 0.0, i) for i in range(5)], 2)
    assert found == list(range(5))
    assert counted[-1] == 0, counted  # counted when it finished, last
