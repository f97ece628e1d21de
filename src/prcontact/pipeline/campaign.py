"""A campaign of scenarios into a contact dataset, and what it shows: the realism figures,
or with the contact monitor deciding (a closed-loop test), what happened to the people."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class CampaignResult:
    """What :func:`simulate_campaign` ran and found.

    Attributes
    ----------
    manifest : dict
        The campaign's manifest (:func:`prcontact.sim.runner.run_campaign`).
    detected : int
        Samples detected in contact, over every event.
    outcome : pandas.DataFrame or None
        With a monitor: what happened to the people
        (:func:`prcontact.safety.outcome.outcome_table`).
    realism : dict or None
        Without a monitor: the realism figures (:func:`prcontact.sim.realism.realism`).
    """

    manifest: dict
    detected: int
    outcome: pd.DataFrame | None
    realism: dict | None


def simulate_campaign(
    config: Path,
    out: Path,
    monitor: Path | None,
    monitor_config: Path,
    n_jobs: int = -1,
    scheduler: str | None = None,
    quick: bool = False,
) -> CampaignResult:
    """Run a campaign into ``out`` (resumed if it exists) and summarise it.

    Parameters
    ----------
    config : Path
        Campaign file.
    out : Path
        Output directory.
    monitor : Path or None
        Models directory: the contact monitor decides live in every run (a closed-loop
        test); None: the scenario files' reactions.
    monitor_config : Path
        The monitor's configuration (with ``monitor``).
    n_jobs : int
        Worker processes; -1 for all cores.
    scheduler : str, optional
        Dask scheduler address.
    quick : bool
        First configuration, one repetition.

    Returns
    -------
    CampaignResult
        The manifest, the detected samples, and the outcome table (with a monitor) or
        the realism figures (without).
    """
    from prcontact.data.store import load_dataset
    from prcontact.safety.outcome import outcome_table
    from prcontact.sim.realism import realism
    from prcontact.sim.runner import load_monitor, run_campaign

    spec = None if monitor is None else load_monitor(monitor, monitor_config)
    manifest = run_campaign(
        config, out, n_jobs=n_jobs, scheduler=scheduler, quick=quick, monitor=spec
    )
    data = load_dataset(out)
    detected = int(data.events["n_detected_samples"].sum())
    if spec is not None:
        return CampaignResult(manifest, detected, outcome_table(data.events), None)
    return CampaignResult(manifest, detected, None, realism(data.events, data.samples))
