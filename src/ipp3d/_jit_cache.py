"""Where numba keeps its compiled kernels: a folder keyed by the package's source.

numba's own cache checks only the source file of the function it compiled, so a kernel
that calls a jitted function from another module (the reachability test inside the
graph sampler and the search planners) would keep running stale machine code after that
other module changed. Keying the cache folder on a hash of all of the package's source
files makes any change recompile everything once. ``NUMBA_CACHE_DIR``, when set by the
user, is respected.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def source_digest() -> str:
    """Short hash of every ``.py`` file of the package (paths and contents)."""
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        h.update(str(path.relative_to(_PACKAGE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def configure() -> None:
    """Point numba's cache at ``<cache home>/ipp3d/numba-<digest>`` unless the user chose one."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    folder = str(home / "ipp3d" / f"numba-{source_digest()}")
    os.environ["NUMBA_CACHE_DIR"] = folder
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba was imported first: its config is already read
        config.CACHE_DIR = folder
