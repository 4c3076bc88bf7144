import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from flutter_env.numba_cache import cache_folder

CALLER = """
from numba import njit

from pkg.callee import value


@njit(cache=True)
def caller():
    return value() + 10
"""
CALLEE = """
from numba import njit


@njit(cache=True)
def value():
    return {value}
"""
RUN = """
import sys
from pathlib import Path

import pytest

sys.path.insert(0, {folder!r})
from flutter_env.numba_cache import use_source_keyed_cache

use_source_keyed_cache(Path({folder!r}) / "pkg")
from pkg.caller import caller

print(caller())
"""


def _write_package(folder: Path, value: int) -> None:
    package = folder / "pkg"
    package.mkdir(exist_ok=True)
    (package / "__init__.py").write_text("")
    (package / "caller.py").write_text(CALLER)
    (package / "callee.py").write_text(CALLEE.format(value=value))


def _run(folder: Path, cache: Path) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    script = textwrap.dedent(RUN.format(folder=str(folder)))
    return subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True).stdout


@pytest.mark.slow  # compiles in a fresh interpreter
def test_a_changed_callee_in_another_file_is_recompiled_into_its_cached_caller(tmp_path):
    # numba checks a cached function against its own file only: with its own cache beside the
    # sources, the second run loads the caller compiled with the old callee and prints 11 again
    # (seen with numba 0.68.1)
    _write_package(tmp_path, 1)
    assert _run(tmp_path, tmp_path / "cache").strip() == "11"
    _write_package(tmp_path, 2)
    assert _run(tmp_path, tmp_path / "cache").strip() == "12"


def test_cache_folder_follows_the_sources_and_is_not_nested_again(tmp_path):
    _write_package(tmp_path, 1)
    root = tmp_path / "pkg"
    first = cache_folder(root, tmp_path / "base")
    assert first == cache_folder(root, tmp_path / "base")
    assert first.parent == tmp_path / "base" and first.name.startswith("numba-")
    assert cache_folder(root, first) == first  # a child process inherits the folder itself
    (root / "callee.py").write_text(CALLEE.format(value=3))
    assert cache_folder(root, tmp_path / "base") != first


def test_the_environment_layer_is_left_out_of_the_cache_key(tmp_path):
    """Editing ``envs/`` (no compiled code, never imported by the physics: tests/test_layers.py)
    keeps the compiled cache; editing any other source does not."""
    _write_package(tmp_path, 1)
    root = tmp_path / "pkg"
    (root / "envs").mkdir()
    (root / "envs" / "env.py").write_text("REWARD = 1\n")
    first = cache_folder(root, tmp_path / "base")
    (root / "envs" / "env.py").write_text("REWARD = 2\n")
    assert cache_folder(root, tmp_path / "base") == first
    (root / "other.py").write_text("X = 1\n")
    assert cache_folder(root, tmp_path / "base") != first


@pytest.mark.slow  # compiles in a fresh interpreter
def test_an_unwritable_cache_folder_falls_back_to_the_temporary_directory(tmp_path):
    """A read-only cache location must not stop the first compiled function ("no locator
    available"): the cache moves to the temporary directory, with a warning that says so."""
    _write_package(tmp_path, 5)
    blocker = tmp_path / "a-file"
    blocker.write_text("a file where the cache folder should be")
    temp = tmp_path / "temp"
    temp.mkdir()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(blocker / "cache"), "TMPDIR": str(temp)}
    script = textwrap.dedent(RUN.format(folder=str(tmp_path)))
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "15", done.stderr
    assert "cannot be written" in done.stderr and list(temp.glob("flutter_env-numba-*"))


def test_the_opt_out_leaves_the_environment_alone(tmp_path):
    script = "import os, flutter_env; print(os.environ.get('NUMBA_CACHE_DIR', 'unset'))"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    default = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    assert "numba-" in default.stdout
    env["FLUTTER_ENV_NUMBA_CACHE"] = "off"
    opted_out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    assert opted_out.stdout.strip() == "unset"
