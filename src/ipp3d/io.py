"""File output shared by every layer: atomic writes and checked output locations.

Every result file is written to a temporary file in the target folder and renamed over
the target, so a reader (or a killed process) never sees a half-written file. The final
file gets the permissions any new file gets under the user's umask (``0666 & ~umask``),
not the private ``0600`` of a temporary file, so colleagues and web servers can read
shared results.

An output folder or file is checked before any work (:func:`prepare_out_dir`,
:func:`prepare_out_file`), and an OSError while writing outputs becomes a one-line
:class:`~ipp3d.errors.OutputError` naming the location (:func:`writing_output`).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from ipp3d.errors import OutputError

try:  # POSIX advisory locks; elsewhere folders are not locked
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

LOCK_FILE = ".lock"
"""Name of the lock file :func:`exclusive_folder` holds in a folder."""

_NEW_FILE_MODE = 0o666
"""Mode requested for a new regular file before the umask is applied (as ``open`` does)."""


_TEMP_NAME_CHARS = 64
"""Characters of the target's name kept in its temporary file's name."""


def _umask() -> int:
    # os.umask can only be read by setting it; restore it at once.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # the temporary name must stay a valid name when the target's is near the limit
    prefix = f".{path.name[:_TEMP_NAME_CHARS]}."
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _NEW_FILE_MODE & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        Path(tmp).replace(path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, data: Any) -> None:
    """Write pretty JSON atomically."""
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def write_csv(path: str | Path, columns: Sequence[str], rows: Iterable[dict[str, Any]]) -> None:
    """Write a CSV with a header atomically; floats keep full precision."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: row[k] for k in columns})
    atomic_write_text(path, buf.getvalue())


# -- output locations ----------------------------------------------------------------------
WRITE_CHECK_PREFIX = ".ipp3d-write-check-"
"""Name prefix of the probe file that proves an output folder is writable."""
SHOWN_PATH_CHARS = 120
"""Longer paths are shortened in error messages (a too-long name would flood the line)."""


def path_exists(path: Path) -> bool:
    """``path.exists()`` that is False, not an OSError, for a name the system refuses."""
    try:
        return path.exists()
    except OSError:
        return False


def _shown(path: Path) -> str:
    text = str(path)
    if len(text) <= SHOWN_PATH_CHARS:
        return text
    half = SHOWN_PATH_CHARS // 2
    return f"{text[:half]}...{text[-half:]}"


def _os_reason(exc: OSError) -> str:
    """A short reason for an OSError, without the path it names."""
    return exc.strerror or type(exc).__name__


def output_error(path: Path, exc: OSError, flag: str = "--out") -> OutputError:
    """The one-line error for an output path that cannot be written."""
    if isinstance(exc, FileExistsError | NotADirectoryError):
        is_file = path_exists(path) and not path.is_dir()
        why = "it is a file, not a folder" if is_file else "a path above it is a file"
    else:
        why = _os_reason(exc)
    return OutputError(f"{flag} {_shown(path)}: cannot write there ({why})")


def _check_writable_dir(path: Path) -> None:
    """Create folder ``path`` and create/remove a probe file in it (raises OSError)."""
    path.mkdir(parents=True, exist_ok=True)
    fd, probe = tempfile.mkstemp(prefix=WRITE_CHECK_PREFIX, dir=path)
    os.close(fd)
    Path(probe).unlink()


def prepare_out_dir(path: Path, flag: str = "--out") -> Path:
    """Create the output folder ``path`` and prove it is writable, before any work.

    A probe file is created in the folder and removed again. An existing file at
    ``path``, a file above it, a read-only folder or a too-long name is a one-line
    :class:`OutputError`.
    """
    path = Path(path)
    try:
        _check_writable_dir(path)
    except OSError as exc:
        raise output_error(path, exc, flag) from None
    return path


def prepare_out_file(path: Path, flag: str = "--out") -> Path:
    """Check that the output file ``path`` can be written: its folder is prepared."""
    path = Path(path)
    if path_exists(path) and path.is_dir():
        raise OutputError(f"{flag} {_shown(path)}: is a folder; give a file name")
    try:
        _check_writable_dir(path.parent)
    except OSError as exc:
        raise output_error(path, exc, flag) from None
    return path


@contextlib.contextmanager
def writing_output(path: Path, flag: str = "--out") -> Iterator[None]:
    """Turn an OSError raised while writing outputs under ``path`` into an OutputError."""
    try:
        yield
    except OSError as exc:
        raise output_error(path, exc, flag) from None


@contextlib.contextmanager
def exclusive_folder(folder: Path, busy: str) -> Iterator[None]:
    """Hold ``folder``'s lock file while the block runs; another holder is an OutputError
    with the message ``busy`` (what runs there and what to do).

    The lock is an ``flock`` on :data:`LOCK_FILE`, so the operating system releases it
    when the process exits, however it dies.
    """
    if fcntl is None:
        yield
        return
    fd = os.open(Path(folder) / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(busy) from None
        yield
    finally:
        os.close(fd)
