"""File input and output.

Output is loss-free: every result is written to a temporary file and renamed. Input
files (JSON, Parquet) are read with one error for every way they can be wrong (missing,
a directory, empty, unreadable, not of their format), naming the file and the fix.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from prcontact.errors import PrcontactError

if TYPE_CHECKING:
    import pyarrow as pa

T = TypeVar("T")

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


def read_checked(
    path: str | Path,
    parse: Callable[[Path], T],
    kind: str,
    error: type[PrcontactError],
    fix: str,
    invalid: tuple[type[Exception], ...] = (ValueError,),
) -> T:
    """Parse an input file; every way it can be wrong raises ``error`` naming it.

    Parameters
    ----------
    path : str or Path
        The file.
    parse : callable
        Reads the file's content from its path.
    kind : str
        The file's format for the messages: ``JSON``, ``Parquet``, ``TOML``.
    error : type
        The error to raise, for example ``DatasetError``.
    fix : str
        What to do about it, the end of every message (``run prcontact evaluate``).
    invalid : tuple of type
        The exceptions of ``parse`` that mean the content is not of its format.

    Returns
    -------
    object
        What ``parse`` returns.

    Raises
    ------
    PrcontactError
        ``error``, for a missing file, a directory, an empty file, a file that cannot be
        read or is not of its format.
    """
    path = Path(path)
    if path.is_dir():
        raise error(f"{path}: is a directory; {fix}")
    if not path.is_file():
        raise error(f"{path}: no such file; {fix}")
    if path.stat().st_size == 0:
        raise error(f"{path}: is empty; {fix}")
    try:
        return parse(path)
    except invalid as e:
        raise error(f"{path}: not valid {kind} ({e}); {fix}") from None
    except OSError as e:
        raise error(f"{path}: cannot be read ({e.strerror or e}); {fix}") from None


def read_json(path: str | Path, error: type[PrcontactError], fix: str) -> Any:
    """Parse a JSON file (UTF-8), as :func:`read_checked` checks it.

    Parameters
    ----------
    path : str or Path
        The file.
    error : type
        The error to raise.
    fix : str
        What to do about a bad file.

    Returns
    -------
    object
        The document.
    """
    return read_checked(path, lambda p: json.loads(p.read_bytes()), "JSON", error, fix)


def parquet_errors() -> tuple[type[Exception], ...]:
    """The errors with which pyarrow meets a file that is not a Parquet table.

    Returns
    -------
    tuple of type
        For an ``except`` clause (pyarrow is imported only when a file is read).
    """
    import pyarrow as pa

    return (ValueError, pa.ArrowException)


def read_parquet_table(
    path: str | Path, error: type[PrcontactError], fix: str, columns: list[str] | None = None
) -> pa.Table:
    """Read a Parquet file with pyarrow alone (no pandas: a robot PC's replay), as
    :func:`read_checked` checks it.

    Parameters
    ----------
    path : str or Path
        The file.
    error : type
        The error to raise.
    fix : str
        What to do about a bad file.
    columns : list of str, optional
        Read only these.

    Returns
    -------
    pyarrow.Table
        The table.
    """
    import pyarrow.parquet as pq

    def parse(p: Path) -> pa.Table:
        return pq.read_table(p, columns=columns)

    return read_checked(path, parse, "Parquet", error, fix, parquet_errors())
