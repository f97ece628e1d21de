"""Reading Parquet tables into pandas with errors that name the file and the fix (the
offline layers' twin of :func:`prcontact.io.read_parquet_table`, which the robot side
uses without pandas)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from prcontact.errors import PrcontactError
from prcontact.io import parquet_errors, read_checked


def read_parquet(
    path: str | Path, error: type[PrcontactError], fix: str, columns: list[str] | None = None
) -> pd.DataFrame:
    """Read a Parquet file into pandas, as :func:`read_checked` checks it.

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
    pandas.DataFrame
        The table (``pandas.read_parquet``).
    """

    def parse(p: Path) -> pd.DataFrame:
        return pd.read_parquet(p, columns=columns)

    return read_checked(path, parse, "Parquet", error, fix, parquet_errors())
