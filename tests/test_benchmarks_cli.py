"""Every benchmark script answers --help and refuses an unknown option without starting its work."""

import pytest
from conftest import ROOT

SCRIPTS = sorted(path.stem for path in (ROOT / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("script", SCRIPTS)
def test_a_benchmark_answers_help_and_refuses_an_unknown_option(script, capsys, monkeypatch):
    import importlib

    monkeypatch.syspath_prepend(str(ROOT))  # benchmarks/ sits at the repository root
    module = importlib.import_module(f"benchmarks.{script}")
    with pytest.raises(SystemExit) as exit_:
        module.main(["--help"])
    assert exit_.value.code == 0 and module.__doc__.splitlines()[0] in " ".join(capsys.readouterr().out.split())
    with pytest.raises(SystemExit) as exit_:
        module.main(["no-such-folder", "--no-such-option"])  # a positional too, for the scripts that need one
    assert exit_.value.code == 2 and "--no-such-option" in capsys.readouterr().err
