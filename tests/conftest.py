import socket
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]  # the repository: train.py, benchmarks/, docs/


@pytest.fixture(autouse=True)
def sb3_log_folder(tmp_path_factory, monkeypatch):
    """Stable-Baselines3 models made in tests log into the session's temporary folder: SB3's
    default logger makes a folder of its own in the system's temp dir at every learn()."""
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path_factory.getbasetemp() / "sb3"))


@pytest.fixture
def cold_cache(tmp_path, monkeypatch):
    """An LCO cache of the test's own: it starts cold."""
    monkeypatch.setenv("FLUTTER_ENV_CACHE", str(tmp_path / "lco-cache"))
    return tmp_path / "lco-cache"


@pytest.fixture
def shared_cache(tmp_path_factory, monkeypatch):
    """An LCO cache shared by the tests of one worker, apart from the user's."""
    monkeypatch.setenv("FLUTTER_ENV_CACHE", str(tmp_path_factory.getbasetemp() / "lco-cache"))


@pytest.fixture(scope="session")
def small_schedule():
    """The realistic tier's gain schedule on a small grid (V 2.0-2.2, free air and H = 0.5), with
    the benchmark's weights and identification length: a few designs, quick to build."""
    from agents.baselines import SCHEDULE_LENGTH, SCHEDULE_WEIGHTS
    from agents.lqg import build_schedule
    from flutter_env.envs.tiers import TIERS

    realistic = TIERS["realistic"].settings
    return build_schedule(realistic["actuator"], realistic["sensors"], ("h", "theta", "theta_rate"),
                          speeds=(2.0, 2.1, 2.2), heights=(None, 0.5), weights=SCHEDULE_WEIGHTS,
                          length=SCHEDULE_LENGTH)  # fmt: skip


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def assert_usage_error(main, args: list[str], message: str, capsys) -> None:
    """``main(args)`` stops at parse time with argparse's exit code 2 and ``message`` on stderr."""
    with pytest.raises(SystemExit) as exit_:
        main(args)
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def closed_port() -> int:
    """A local port that nothing listens on (bound, then released)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


__all__ = ["assert_usage_error", "closed_port", "ROOT"]
