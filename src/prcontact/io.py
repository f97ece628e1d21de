"""Loss-free file output: every result is written to a temporary file and renamed."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    A crash or an exception leaves the old file (or no file) in place, never a partial one.

    Parameters
    ----------
    path : str or Path
        The final file.

    Yields
    ------
    Path
        Where to write; it has the same suffix as ``path`` (matplotlib picks the format
        from it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes it private; give it the usual mode
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text(path: str | Path, text: str) -> Path:
    """Write a text file atomically.

    Parameters
    ----------
    path : str or Path
        The file.
    text : str
        Its content.

    Returns
    -------
    Path
        The written file.
    """
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path: str | Path, data: Any) -> Path:
    """Write a JSON file atomically (indented, keys in insertion order).

    Parameters
    ----------
    path : str or Path
        The file.
    data : object
        JSON-serialisable data.

    Returns
    -------
    Path
        The written file.
    """
    return write_text(path, json.dumps(data, indent=2) + "\n")


def write_with(path: str | Path, writer: Callable[[Path], None]) -> Path:
    """Let ``writer`` write a temporary file, then move it to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
        The file.
    writer : callable
        Called with the temporary path, for example ``figure.savefig``.

    Returns
    -------
    Path
        The written file.
    """
    with atomic_path(path) as tmp:
        writer(tmp)
    return Path(path)
