"""Where numba keeps its compiled kernels: a folder keyed by the package's source.

numba's own cache checks only the source file of the function it compiled, so a kernel
that calls a jitted function from another module (the reachability test inside the
graph sampler and the search planners) would keep running stale machine code after that
other module changed. Keying the cache folder on a hash of all of the package's source
files makes any change recompile everything once. ``NUMBA_CACHE_DIR``, when set by the
user, is respected (and nothing in it is ever removed).

Each source version gets its own ``numba-<digest>`` folder; when a version's folder is
first set up, the sibling folders of other versions that nobody has touched for
:data:`STALE_AFTER_S` are removed, so the cache does not grow with every upgrade. The
grace period keeps the folder of another version that is running at the same time (a
second installation, an older process still compiling); the folder in use is touched
once by every process that uses it. Removal is best effort: another process may be
removing the same folder.

numba fixes a kernel's cache folder when the kernel is *decorated*, so the folder must be
set up before the first kernel module runs its decorators, and only a process that
compiles kernels pays for hashing the source. Every kernel of the package is decorated
with :func:`jit`, which does it at its first use (``tests/test_jit_cache.py`` checks that
no module decorates with a bare ``numba.njit``).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import re
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

_PACKAGE = Path(__file__).resolve().parent
_DIGEST_CHARS = 16
"""Hex digits of the source hash in a cache folder's name."""
_PREFIX = "numba-"
_TRASH = ".removing-"
"""Suffix (plus a process id) of a stale folder while it is being removed."""
_STALE_NAME = re.compile(rf"{_PREFIX}[0-9a-f]{{{_DIGEST_CHARS}}}({re.escape(_TRASH)}[0-9]+)?")
"""Names of the folders this module creates (and may remove)."""
STALE_AFTER_S = 3600.0
"""A version's cache folder with nothing modified for this long is no longer in use."""


def source_digest() -> str:
    """Short hash of every ``.py`` file of the package (paths and contents)."""
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        h.update(str(path.relative_to(_PACKAGE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:_DIGEST_CHARS]


def cache_root() -> Path:
    """``<cache home>/ipp3d``: ``$XDG_CACHE_HOME`` or ``~/.cache``."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ipp3d"


def configure() -> None:
    """Point numba's cache at ``<cache home>/ipp3d/numba-<digest>`` unless the user chose one."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    root = cache_root()
    folder = root / f"{_PREFIX}{source_digest()}"
    if folder.is_dir():
        _touch(folder)
    else:  # first use of this source version
        with contextlib.suppress(OSError):  # numba reports an unusable cache itself
            folder.mkdir(parents=True, exist_ok=True)
        remove_stale(root, keep=folder.name)
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    config: Any = sys.modules.get("numba.core.config")  # its settings are module globals
    if config is not None:  # numba was imported first: its config is already read
        config.CACHE_DIR = str(folder)


@functools.cache
def ensure_configured() -> None:
    """:func:`configure`, once per process (before the first kernel is decorated)."""
    configure()


def jit(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(cache=True, **options)`` with the cache folder of this source version.

    Decorate kernels with ``@jit(nogil=True)``: the folder is set up at the first
    decoration, so that its cached machine code is never stale (see the module docstring).
    ``cache=False`` compiles per process (a kernel that calls a ctypes function cannot be
    cached: its address is compiled in).
    """
    ensure_configured()
    import numba

    options.setdefault("cache", True)
    return numba.njit(**options)


def remove_stale(
    root: Path, keep: str, now: float | None = None, grace_s: float = STALE_AFTER_S
) -> list[Path]:
    """Remove the cache folders of other versions under ``root``, unused for ``grace_s``.

    Only real folders (no links) named like this module's folders are considered, and
    only when nothing inside was modified within ``grace_s`` seconds before ``now``
    (default: the current time). Each is first renamed, so that a process setting up
    the same version afterwards starts a fresh folder; errors are ignored. Returns the
    folders removed (their original paths).
    """
    now = time.time() if now is None else now
    try:
        entries = list(os.scandir(root))
    except OSError:
        return []
    removed = []
    for entry in entries:
        if entry.name == keep or not _STALE_NAME.fullmatch(entry.name):
            continue
        try:
            if not entry.is_dir(follow_symlinks=False):
                continue
        except OSError:
            continue
        path = Path(entry.path)
        if now - _newest_mtime(path) < grace_s:
            continue
        if _TRASH in entry.name:  # left over by an interrupted removal
            trash = path
        else:
            trash = path.with_name(f"{entry.name}{_TRASH}{os.getpid()}")
            try:
                path.rename(trash)
            except OSError:
                continue  # gone already, or another process took it
        shutil.rmtree(trash, ignore_errors=True)
        removed.append(path)
    return removed


def _newest_mtime(folder: Path) -> float:
    """The latest modification time of ``folder`` and everything in it (links not followed)."""
    try:
        newest = folder.lstat().st_mtime
    except OSError:
        return time.time()  # vanished or unreadable: treat as in use
    for parent, dirs, files in os.walk(folder):
        for name in (*dirs, *files):
            try:
                newest = max(newest, (Path(parent) / name).lstat().st_mtime)
            except OSError:
                continue
    return newest


def _touch(folder: Path) -> None:
    """Mark ``folder`` as in use (best effort: the cache may be read-only)."""
    with contextlib.suppress(OSError):
        os.utime(folder)
