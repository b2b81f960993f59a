"""The numba cache folder per source version, and the removal of other versions' folders."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numba.core.config
import pytest

from ipp3d import _jit_cache
from ipp3d._jit_cache import STALE_AFTER_S, configure, remove_stale, source_digest

OLD_S = 2 * STALE_AFTER_S
"""Age of a folder nobody has used for long (well past the grace period)."""
DIGEST_A, DIGEST_B, DIGEST_C = "0123456789abcdef", "fedcba9876543210", "00000000ffffffff"


def _age(path: Path, seconds: float) -> None:
    """Set the modification time of ``path`` and everything in it ``seconds`` back."""
    t = time.time() - seconds
    for parent, dirs, files in os.walk(path):
        for name in (*dirs, *files):
            os.utime(Path(parent) / name, (t, t))
    os.utime(path, (t, t))


def _cache_folder(root: Path, name: str, age_s: float) -> Path:
    """A cache folder like numba's (a sub-folder with index and data files), aged."""
    folder = root / name
    (folder / "ipp3d_planners").mkdir(parents=True)
    (folder / "ipp3d_planners" / "mcts._sample-42.py312.nbi").write_bytes(b"index")
    (folder / "ipp3d_planners" / "mcts._sample-42.py312.1.nbc").write_bytes(b"code")
    _age(folder, age_s)
    return folder


def test_remove_stale_removes_only_old_folders_of_other_versions(tmp_path: Path) -> None:
    root = tmp_path / "ipp3d"
    keep = _cache_folder(root, f"numba-{DIGEST_A}", OLD_S)
    stale = _cache_folder(root, f"numba-{DIGEST_B}", OLD_S)
    fresh = _cache_folder(root, f"numba-{DIGEST_C}", STALE_AFTER_S / 2)
    # an old folder in which one file was just written (a version compiling right now)
    compiling = _cache_folder(root, "numba-1111111111111111", OLD_S)
    (compiling / "ipp3d_planners" / "rig_tree._whiten-7.py312.nbi").write_bytes(b"new")
    leftover = _cache_folder(root, f"numba-{DIGEST_B}.removing-123", OLD_S)
    others = [
        _cache_folder(root, name, OLD_S)
        for name in ("numba-xyz", "numba-0123456789ABCDEF", f"numba-{DIGEST_B}x", "models")
    ]
    (root / "numba-2222222222222222").write_bytes(b"a file, not a folder")
    target = _cache_folder(tmp_path, "elsewhere", OLD_S)
    (root / "numba-3333333333333333").symlink_to(target, target_is_directory=True)

    removed = remove_stale(root, keep=keep.name)

    assert sorted(removed) == sorted([stale, leftover])
    assert not stale.exists()
    assert not leftover.exists()
    assert not any(p.name.startswith(f"numba-{DIGEST_B}.removing") for p in root.iterdir())
    for path in (keep, fresh, compiling, *others, target):
        assert (path / "ipp3d_planners").is_dir(), path
    assert (root / "numba-2222222222222222").is_file()
    assert (root / "numba-3333333333333333").is_symlink()


def test_remove_stale_grace_period_is_measured_from_now(tmp_path: Path) -> None:
    root = tmp_path / "ipp3d"
    folder = _cache_folder(root, f"numba-{DIGEST_B}", 0.0)
    now = time.time()
    assert remove_stale(root, keep="", now=now, grace_s=STALE_AFTER_S) == []
    assert remove_stale(root, keep="", now=now + STALE_AFTER_S + 60, grace_s=STALE_AFTER_S) == [
        folder
    ]
    assert not folder.exists()


def test_remove_stale_ignores_a_missing_root(tmp_path: Path) -> None:
    assert remove_stale(tmp_path / "missing", keep="") == []


@pytest.fixture
def cache_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A temporary cache home, with numba's settings restored after the test."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(numba.core.config, "CACHE_DIR", numba.core.config.CACHE_DIR)
    return tmp_path


def test_configure_sets_up_the_version_folder_and_removes_stale_ones(
    cache_home: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root = cache_home / "ipp3d"
    stale = _cache_folder(root, f"numba-{DIGEST_B}", OLD_S)
    fresh = _cache_folder(root, f"numba-{DIGEST_C}", 0.0)
    current = root / f"numba-{source_digest()}"

    configure()

    assert current.is_dir()
    assert os.environ["NUMBA_CACHE_DIR"] == str(current)
    assert str(current) == numba.core.config.CACHE_DIR
    assert not stale.exists()
    assert fresh.is_dir()

    # later imports of the same version only mark its folder as in use
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    later_stale = _cache_folder(root, f"numba-{DIGEST_A}", OLD_S)
    _age(current, OLD_S)
    configure()
    assert later_stale.is_dir()
    assert time.time() - current.stat().st_mtime < STALE_AFTER_S


def test_configure_keeps_a_user_cache_dir(
    cache_home: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    user = cache_home / "mine"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(user))
    stale = _cache_folder(cache_home / "ipp3d", f"numba-{DIGEST_B}", OLD_S)
    configure()
    assert os.environ["NUMBA_CACHE_DIR"] == str(user)
    assert stale.is_dir()
    assert not (cache_home / "ipp3d" / f"numba-{source_digest()}").exists()


def test_cache_root_defaults_to_the_home_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert _jit_cache.cache_root() == Path.home() / ".cache" / "ipp3d"


def test_every_kernel_is_decorated_through_the_cache_aware_jit() -> None:
    # a bare numba.njit(cache=True) would fix its cache folder before ours is set up
    package = Path(__file__).resolve().parents[1] / "src" / "ipp3d"
    bare = [
        f"{path.relative_to(package)}:{n}"
        for path in sorted(package.rglob("*.py"))
        if path.name != "_jit_cache.py"
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if "numba.njit" in line or "@njit" in line or "numba.jit(" in line
    ]
    assert bare == []


def test_importing_the_package_does_not_hash_the_source() -> None:
    import subprocess
    import sys

    code = (
        "import ipp3d, ipp3d.config, sys; "
        "print('ipp3d._jit_cache' in sys.modules, 'numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
