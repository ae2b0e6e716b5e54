"""Output files that are checked before the work and never left half written.

``check_file``/``check_directory`` say, before a long computation, whether a path can be
written (``OutputError`` names the path and why); ``atomic_write``/``atomic_path`` write a
temporary file in the target's directory, fsync it and rename it over the target, so a
crash leaves the old file or the new one, never half of one; ``write_with_fallback`` puts
a computed result somewhere safe when its requested path fails after the work.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from contract.files import atomic_path, atomic_write

__all__ = ["OutputError", "atomic_path", "atomic_write", "check_directory", "check_file",
           "fallback_path", "write_with_fallback"]


class OutputError(OSError):
    """An output path that cannot be written; the message names the path and why."""


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


def _existing_ancestor(path: Path) -> Path:
    """The nearest ancestor of ``path`` (itself excluded) that exists."""
    for parent in path.absolute().parents:
        if parent.exists():
            return parent
    return Path(path.absolute().anchor)


def _probe(directory: Path, target: Path) -> None:
    """Create and remove a temporary file in ``directory`` (works for root, unlike access)."""
    try:
        fd, name = tempfile.mkstemp(dir=directory, prefix=".selfcal-probe-")
    except OSError as exc:
        raise OutputError(f"{target}: cannot write in {directory} ({_reason(exc)})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)


def _check_parent(path: Path, target: Path) -> None:
    """``path``'s directory exists and is writable, or can be created under a writable one."""
    parent = path.absolute().parent
    if parent.exists():
        if not parent.is_dir():
            raise OutputError(f"{target}: {parent} is not a directory")
        _probe(parent, target)
        return
    ancestor = _existing_ancestor(parent)
    if not ancestor.is_dir():
        raise OutputError(f"{target}: {ancestor} is a file, not a directory")
    _probe(ancestor, target)


def check_file(path: Path) -> None:
    """Raise OutputError unless the file ``path`` can be (re)written; creates nothing."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a directory; give a file name")
    if path.exists() and not path.is_file():
        return  # a device or pipe (/dev/stdout): written in place, see atomic_path
    _check_parent(path, path)


def check_directory(path: Path) -> None:
    """Raise OutputError unless files can be written in the directory ``path`` (made later)."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise OutputError(f"{path}: exists and is not a directory")
        _probe(path, path)
        return
    _check_parent(path / "x", path)


def fallback_path(name: str) -> Path:
    """A fresh file path in a new private temporary directory, for results that must survive."""
    return Path(tempfile.mkdtemp(prefix="selfcal-")) / Path(name).name


def write_with_fallback(path: Path, data: str | bytes) -> tuple[Path | None, str | None]:
    """Write ``data`` to ``path``, else to a fallback file.

    Returns (where it was written or None when nowhere, the error for ``path`` or None).
    """
    try:
        return atomic_write(path, data), None
    except OSError as exc:
        error = f"cannot write {path} ({_reason(exc)})"
    try:
        return atomic_write(fallback_path(Path(path).name), data), error
    except OSError:
        return None, error
