"""The README's Python snippets run as a newcomer copies them, and print what it says they print."""

import re
import subprocess
import sys

import pytest
from conftest import ROOT

BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)


def test_the_readme_has_its_snippets():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_a_readme_snippet_runs_as_copied(index, tmp_path):
    """In a fresh interpreter from another folder: nothing it needs may come from the test run."""
    done = subprocess.run([sys.executable, "-c", BLOCKS[index]], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    if index == 0:  # the quick start says what it prints
        printed = re.search(r"prints `(.*?)`", (ROOT / "README.md").read_text()).group(1)
        assert done.stdout.splitlines()[0] == printed
