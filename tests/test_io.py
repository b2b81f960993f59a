"""Atomic writes keep the mode any new file gets under the user's umask."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest

from ipp3d.io import atomic_write_bytes, atomic_write_text

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX file modes")


@pytest.fixture
def umask() -> Iterator[None]:
    """Restore the process umask after the test changes it."""
    old = os.umask(0o022)
    os.umask(old)
    yield
    os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.usefixtures("umask")
def test_new_and_rewritten_files_get_the_umask_mode(tmp_path: Path) -> None:
    os.umask(0o022)
    path = tmp_path / "result.bin"
    atomic_write_bytes(path, b"one")
    assert _mode(path) == 0o644
    atomic_write_bytes(path, b"two")  # rewriting an existing 0644 file keeps 0644
    assert _mode(path) == 0o644
    assert path.read_bytes() == b"two"
    os.umask(0o077)
    private = tmp_path / "private.txt"
    atomic_write_text(private, "secret")
    assert _mode(private) == 0o600


@pytest.mark.usefixtures("umask")
def test_no_temporary_file_is_left_behind(tmp_path: Path) -> None:
    os.umask(0o022)
    atomic_write_bytes(tmp_path / "a.bin", b"x")
    assert [p.name for p in tmp_path.iterdir()] == ["a.bin"]


def test_a_name_at_the_length_limit_can_be_written(tmp_path):
    from ipp3d.io import atomic_write_text

    name = "r" * 250 + ".json"  # 255 bytes: the longest valid name
    atomic_write_text(tmp_path / name, "{}\n")
    assert (tmp_path / name).read_text() == "{}\n"
    assert [p.name for p in tmp_path.iterdir()] == [name]
