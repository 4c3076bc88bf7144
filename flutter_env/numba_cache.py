"""Where numba keeps the package's compiled functions: one folder per version of the sources.

numba checks a cached function against its own file's time stamp only. A caller cached in one
file keeps the machine code of the callees it was compiled with, so after an update of a callee
in another file it would load and run the old code (seen here: ``coupled.step`` kept a replaced
``advance_wake`` and gave the old trajectories). Keying the whole cache by a hash of every
source file of the package makes any change recompile everything once, and two checkouts of
different versions (``benchmarks/bench_revisions.py``) keep their own caches side by side.
The environment layer (``envs/``) is left out of the hash: it holds no compiled code, and the
physics never imports it (``tests/test_layers.py``), so no compiled function can depend on it;
editing the environment does not recompile the physics.

Why the process environment is changed on ``import flutter_env``: numba reads ``NUMBA_CACHE_DIR``
when it is first imported and again whenever a ``NUMBA_*`` variable changes, and child processes
(joblib workers, ``SubprocVecEnv``) read it on their own, so the environment variable is the one
setting that every compile in this process and its children sees; ``numba.config.CACHE_DIR``
alone would be lost at numba's next reload. Set ``FLUTTER_ENV_NUMBA_CACHE=off`` before the import
to leave the environment and numba's configuration as they are (numba then caches beside the
sources, with the stale-callee hazard above).
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

__all__ = ["source_digest", "cache_folder", "use_source_keyed_cache", "OPT_OUT"]

# enough hex digits that two versions of the sources never share a folder by chance
DIGEST_LENGTH = 16
# the environment variable (and its value) that leaves numba's cache setting alone
OPT_OUT = ("FLUTTER_ENV_NUMBA_CACHE", "off")
# folders under the package whose sources compiled code cannot depend on (see the docstring)
UNHASHED = ("envs",)


def source_digest(root: Path) -> str:
    """Hash of every ``.py`` file under ``root`` but those in :data:`UNHASHED` folders: their paths
    relative to it and their bytes."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if path.relative_to(root).parts[0] in UNHASHED:
            continue
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()[:DIGEST_LENGTH]


def cache_folder(root: Path, base: str | os.PathLike | None = None) -> Path:
    """The cache folder of the sources under ``root``: ``base`` (default ``$NUMBA_CACHE_DIR`` or
    the user's cache directory) / ``numba-<digest>``, or ``base`` itself if it is that folder
    (a child process inherits the setting of :func:`use_source_keyed_cache`)."""
    name = f"numba-{source_digest(root)}"
    if base is None:
        base = os.environ.get("NUMBA_CACHE_DIR")
    if not base:
        from platformdirs import user_cache_dir

        base = user_cache_dir("flutter_env")
    base = Path(base)
    return base if base.name == name else base / name


def _writable(folder: Path) -> bool:
    """Whether ``folder`` exists or can be made, and takes a file."""
    import tempfile

    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def use_source_keyed_cache(root: Path) -> Path | None:
    """Point numba's cache at :func:`cache_folder`, for this process and its children; with
    :data:`OPT_OUT` set, do nothing and return ``None``.

    Must run before the modules with ``@njit(cache=True)`` are imported: numba picks a
    function's cache folder when it is decorated. Sets ``NUMBA_CACHE_DIR`` (which numba reads
    when it is first imported, without importing it here) and, if numba is already imported,
    ``numba.config.CACHE_DIR``. Where the folder cannot be written (a read-only home, say) it
    warns and uses a folder of the same name in the system's temporary directory, and failing
    that a new temporary folder: numba itself would otherwise stop at the first compiled
    function with "no locator available" when the sources are read-only too.
    """
    if os.environ.get(OPT_OUT[0], "").strip().lower() == OPT_OUT[1]:
        return None
    folder = cache_folder(root)
    if not _writable(folder):
        import tempfile
        import warnings

        fallback = Path(tempfile.gettempdir()) / f"flutter_env-{folder.name}"
        if not _writable(fallback):
            fallback = Path(tempfile.mkdtemp(prefix=f"flutter_env-{folder.name}-"))
        warnings.warn(
            f"numba's cache folder {folder} cannot be written; compiled code goes to {fallback} instead "
            "(set NUMBA_CACHE_DIR to a writable folder to keep it between sessions)",
            RuntimeWarning,
            stacklevel=2,
        )
        folder = fallback
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    numba = sys.modules.get("numba")
    if numba is not None:  # its configuration was read when it was imported
        numba.config.CACHE_DIR = str(folder)
    return folder
