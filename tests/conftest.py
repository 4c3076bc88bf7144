import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def assert_usage_error(main, args: list[str], message: str, capsys) -> None:
    """``main(args)`` stops at parse time with argparse's exit code 2 and ``message`` on stderr."""
    with pytest.raises(SystemExit) as exit_:
        main(args)
    assert exit_.value.code == 2 and message in capsys.readouterr().err


__all__ = ["assert_usage_error"]
