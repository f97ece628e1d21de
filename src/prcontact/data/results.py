"""Result folders: the tables and JSON files a job writes, with one reader and one writer.

Each job writes one folder, and everything that reads it goes through
:class:`ResultFolder`, so a missing file names the job that makes it::

    evaluation/  prcontact evaluate   predictions, inner_predictions, sweep, agreement,
                                      searches, danger_<definition>, release (Parquet);
                                      evaluation.json
    compare/     prcontact compare    points, comparison, tuned, certified, sequential,
                                      ratios, ladder, monitor (Parquet); self_check.json,
                                      monitor.toml, fronts.png and .svg

Tables are written atomically (a crash leaves the old file or none, never a part).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from prcontact.data.parquet import read_parquet
from prcontact.errors import DatasetError
from prcontact.io import read_json, write_json, write_with

JOBS = {"evaluation": "evaluate", "compare": "compare"}


class ResultFolder:
    """The folder of one job's results.

    Parameters
    ----------
    root : str or Path
        The folder.
    kind : str
        ``evaluation`` or ``compare``: which job writes it (for the error messages).
    """

    def __init__(self, root: str | Path, kind: str) -> None:
        if kind not in JOBS:
            raise ValueError(f"kind must be one of {tuple(JOBS)}, got {kind!r}")
        self.root = Path(root)
        self.kind = kind

    def _fix(self) -> str:
        return f"run prcontact {JOBS[self.kind]} --out {self.root}"

    def has(self, name: str) -> bool:
        """Whether the table ``name`` is there.

        Parameters
        ----------
        name : str
            The table, without ``.parquet``.

        Returns
        -------
        bool
            It exists.
        """
        return (self.root / f"{name}.parquet").is_file()

    def table(self, name: str, columns: list[str] | None = None) -> pd.DataFrame:
        """Read a table.

        Parameters
        ----------
        name : str
            The table, without ``.parquet``.
        columns : list of str, optional
            Read only these.

        Returns
        -------
        pandas.DataFrame
            Its content.

        Raises
        ------
        DatasetError
            If it is missing or damaged, naming the job that writes it.
        """
        return read_parquet(self.root / f"{name}.parquet", DatasetError, self._fix(), columns)

    def json(self, name: str) -> Any:
        """Read a JSON file.

        Parameters
        ----------
        name : str
            The file, without ``.json``.

        Returns
        -------
        object
            Its content.

        Raises
        ------
        DatasetError
            If it is missing or damaged, naming the job that writes it.
        """
        return read_json(self.root / f"{name}.json", DatasetError, self._fix())

    def write_table(self, name: str, frame: pd.DataFrame) -> Path:
        """Write a table atomically (without its index).

        Parameters
        ----------
        name : str
            The table, without ``.parquet``.
        frame : pandas.DataFrame
            Its content.

        Returns
        -------
        Path
            The written file.
        """
        return write_with(
            self.root / f"{name}.parquet", lambda tmp: frame.to_parquet(tmp, index=False)
        )

    def remove(self, *names: str) -> None:
        """Remove the tables and JSON files ``names`` where an earlier run wrote them, so
        that a run which does not make them leaves none to be read as its own.

        Parameters
        ----------
        *names : str
            Tables or JSON files, without their suffix.
        """
        for name in names:
            for suffix in (".parquet", ".json"):
                (self.root / f"{name}{suffix}").unlink(missing_ok=True)

    def write_json(self, name: str, data: Any) -> Path:
        """Write a JSON file atomically.

        Parameters
        ----------
        name : str
            The file, without ``.json``.
        data : object
            JSON-serialisable content.

        Returns
        -------
        Path
            The written file.
        """
        return write_json(self.root / f"{name}.json", data)
