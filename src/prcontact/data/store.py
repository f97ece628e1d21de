"""A campaign's directory: finished runs written atomically, then the dataset and manifest.

Layout of ``DIR``::

    campaign.json           the campaign definition this directory belongs to
    code.json               fingerprints of the code that simulated the runs (one, unless
                            the code changed between a start and a resume)
    runs/<scenario>/        one finished run: samples.parquet, counterfactuals.parquet,
                            event.json (the directory appears by an atomic rename)
    samples.parquet         all samples, in catalogue order
    events.parquet          all events
    counterfactuals.parquet all counterfactual outcomes
    manifest.json           campaign, seeds, package versions, row counts, SHA-256 of each
                            table (written last)

A killed campaign leaves only whole runs behind (and maybe a ``runs/.tmp-*`` directory,
removed on the next start); re-running skips the finished runs and ends with the same
tables, bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import pandas as pd
import pyarrow as pa

from prcontact.data.parquet import read_parquet
from prcontact.data.schema import TABLES, conform, validate
from prcontact.errors import DatasetError
from prcontact.io import read_json, read_parquet_table, write_json, write_with

FORMAT = "prcontact.dataset"
VERSION = 3  # 3: the decision and the person's outcome per event
# what to do about a directory that is not this campaign's
_ANOTHER_OUT = "use another --out directory or delete this one"
PACKAGES = ("prcontact", "numpy", "scipy", "numba", "mujoco", "ruckig", "pandas", "pyarrow")


def sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    str
        Hex digest.
    """
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def package_versions() -> dict[str, str]:
    """Versions of the packages that shape the data.

    Returns
    -------
    dict of str to str
        Package name to version (``"not installed"`` if missing).
    """
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


class CampaignStore:
    """The directory of one campaign.

    Parameters
    ----------
    root : str or Path
        The directory (created if needed).
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.runs = self.root / "runs"

    def prepare(self, definition: dict) -> None:
        """Bind the directory to a campaign definition, or check that it is bound to it.

        Parameters
        ----------
        definition : dict
            JSON-serialisable description of the campaign (its configuration, the robot
            and bench files' hashes).

        Raises
        ------
        DatasetError
            If the directory is a file, or holds a different campaign.
        """
        if self.root.exists() and not self.root.is_dir():
            raise DatasetError(f"{self.root}: is a file, not a directory; {_ANOTHER_OUT}")
        self.runs.mkdir(parents=True, exist_ok=True)
        for stale in self.runs.glob(".tmp-*"):
            shutil.rmtree(stale, ignore_errors=True)
        path = self.root / "campaign.json"
        if path.exists():
            existing = read_json(path, DatasetError, _ANOTHER_OUT)
            if existing != json.loads(json.dumps(definition)):
                raise DatasetError(
                    f"{self.root} holds another campaign (its campaign.json differs); "
                    f"{_ANOTHER_OUT}"
                )
        else:
            write_json(path, definition)

    def record_code(self, fingerprint: str) -> list[str]:
        """Record that the code of ``fingerprint`` simulates runs here.

        Parameters
        ----------
        fingerprint : str
            A hash of the code that makes the data.

        Returns
        -------
        list of str
            Every fingerprint that simulated runs in this directory, in order.
        """
        codes = self.codes()
        if fingerprint not in codes:
            codes.append(fingerprint)
            write_json(self.root / "code.json", {"fingerprints": codes})
        return codes

    def codes(self) -> list[str]:
        """The fingerprints of :meth:`record_code`.

        Returns
        -------
        list of str
            In order; empty before the first run (or in a directory from before they were
            recorded).
        """
        path = self.root / "code.json"
        if not path.exists():
            return []
        return list(read_json(path, DatasetError, _ANOTHER_OUT)["fingerprints"])

    def run_dir(self, scenario: str) -> Path:
        """Directory of a finished run.

        Parameters
        ----------
        scenario : str
            Scenario name.

        Returns
        -------
        Path
            ``runs/<scenario>``.
        """
        return self.runs / scenario

    def is_done(self, scenario: str) -> bool:
        """Whether a run has been written.

        Parameters
        ----------
        scenario : str
            Scenario name.

        Returns
        -------
        bool
            True if its directory exists (it appears only complete).
        """
        return self.run_dir(scenario).is_dir()

    def write_run(
        self, scenario: str, samples: pd.DataFrame, event: dict, counterfactuals: pd.DataFrame
    ) -> Path:
        """Write one finished run atomically (temporary directory, then rename).

        Parameters
        ----------
        scenario : str
            Scenario name.
        samples, counterfactuals : pandas.DataFrame
            Its tables.
        event : dict
            Its event row.

        Returns
        -------
        Path
            The run's directory.
        """
        self.runs.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{scenario}-", dir=self.runs))
        try:
            conform(samples, "samples").to_parquet(tmp / "samples.parquet", index=False)
            conform(counterfactuals, "counterfactuals").to_parquet(
                tmp / "counterfactuals.parquet", index=False
            )
            (tmp / "event.json").write_text(json.dumps(event, default=_json_scalar) + "\n")
            os.rename(tmp, self.run_dir(scenario))
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        return self.run_dir(scenario)

    def combine(self, scenarios: list[str], definition: dict) -> dict:
        """Join the finished runs into the dataset tables and write the manifest last.

        Parameters
        ----------
        scenarios : list of str
            All runs of the campaign, in catalogue order; all must be finished.
        definition : dict
            The campaign definition (goes into the manifest).

        Returns
        -------
        dict
            The manifest.

        Raises
        ------
        DatasetError
            If a run is missing.
        """
        missing = [s for s in scenarios if not self.is_done(s)]
        if missing:
            raise DatasetError(
                f"{self.root}: {len(missing)} runs are not finished: "
                f"{missing[:5]}; run the campaign again to finish them"
            )
        dirs = [self.run_dir(s) for s in scenarios]
        events = [read_json(d / "event.json", DatasetError, _run_again(d)) for d in dirs]
        tables = {
            "samples": _concat([d / "samples.parquet" for d in dirs], "samples"),
            "events": conform(pd.DataFrame(events), "events"),
            "counterfactuals": _concat(
                [d / "counterfactuals.parquet" for d in dirs], "counterfactuals"
            ),
        }
        files = {}
        for name, frame in tables.items():
            path = write_with(
                self.root / f"{name}.parquet", lambda tmp, f=frame: f.to_parquet(tmp, index=False)
            )
            files[name] = {"file": path.name, "rows": len(frame), "sha256": sha256(path)}
        ev = tables["events"]
        manifest = {
            "format": FORMAT,
            "version": VERSION,
            "campaign": definition,
            "seeds": dict(
                zip(ev["scenario"].astype(str), ev["seed"].astype(int).tolist(), strict=True)
            ),
            "packages": package_versions(),
            "tables": files,
        }
        write_json(self.root / "manifest.json", manifest)
        return manifest


def _run_again(run: Path) -> str:
    return f"delete {run} and run the campaign again (it simulates that run again)"


def _concat(files: list[Path], table: str) -> pd.DataFrame:
    # joined as Arrow tables, whose string categories (dictionaries) differ between runs
    # and are unified once: 3x faster than joining the runs' frames in pandas
    tables = [read_parquet_table(f, DatasetError, _run_again(f.parent)) for f in files]
    joined = pa.concat_tables(tables, promote_options="permissive")
    return conform(joined.unify_dictionaries().to_pandas(), table)


def _json_scalar(value: object) -> object:
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"not JSON serialisable: {value!r}")


@dataclass(frozen=True)
class Dataset:
    """A loaded, validated dataset.

    Attributes
    ----------
    samples, events, counterfactuals : pandas.DataFrame
        The tables.
    manifest : dict
        The manifest.
    root : Path
        Its directory.
    """

    samples: pd.DataFrame
    events: pd.DataFrame
    counterfactuals: pd.DataFrame
    manifest: dict
    root: Path


def load_dataset(root: str | Path, verify_hashes: bool = True) -> Dataset:
    """Load a dataset directory and check it against the schema and its manifest.

    Parameters
    ----------
    root : str or Path
        The campaign directory.
    verify_hashes : bool
        Check every table's SHA-256 against the manifest.

    Returns
    -------
    Dataset
        The tables and the manifest.

    Raises
    ------
    DatasetError
        For a missing manifest or table, a hash or row count that does not match the
        manifest, missing columns, wrong types, NaN in required fields, or events and
        samples that do not refer to each other.
    """
    root = Path(root)
    path = root / "manifest.json"
    if not path.is_file():
        raise DatasetError(
            f"{root}: no manifest.json; is this a campaign directory whose "
            "run finished? (prcontact simulate --out DIR)"
        )
    again = f"simulate the campaign again: prcontact simulate --out {root}"
    manifest = read_json(path, DatasetError, again)
    made = (manifest.get("format"), manifest.get("version")) if isinstance(manifest, dict) else ()
    if made != (FORMAT, VERSION):
        raise DatasetError(f"{path}: not a {FORMAT} manifest of version {VERSION}; {again}")
    tables = {}
    for name in TABLES:
        entry = manifest.get("tables", {}).get(name)
        if entry is None:
            raise DatasetError(f"{path}: lists no '{name}' table; {again}")
        file = root / entry["file"]
        if not file.is_file():
            raise DatasetError(f"{file}: missing (the manifest lists it); {again}")
        if verify_hashes and sha256(file) != entry["sha256"]:
            raise DatasetError(
                f"{file}: its SHA-256 does not match the manifest; the file "
                "was changed or the manifest belongs to other data"
            )
        frame = read_parquet(file, DatasetError, again)
        if len(frame) != entry["rows"]:
            raise DatasetError(f"{file}: {len(frame)} rows, the manifest says {entry['rows']}")
        validate(frame, name, str(file))
        tables[name] = frame
    ids = set(tables["events"]["event_id"])
    for name in ("samples", "counterfactuals"):
        unknown = set(tables[name]["event_id"]) - ids
        if unknown:
            raise DatasetError(
                f"{root / (name + '.parquet')}: event ids {sorted(unknown)[:5]} "
                "are not in the events table"
            )
    return Dataset(tables["samples"], tables["events"], tables["counterfactuals"], manifest, root)
