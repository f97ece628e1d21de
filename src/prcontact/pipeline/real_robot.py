"""The real robot's published experiments replayed on the bench: the protocols' campaigns
(``configs/icra2023.toml``, ``configs/iros2023.toml``), their figures beside the
published ones (:data:`prcontact.sim.realism.PUBLISHED`), into one JSON file the report
reads."""

from __future__ import annotations

from pathlib import Path

from prcontact.control.reactions import OPENINGS, RETRACTION
from prcontact.data.store import load_dataset
from prcontact.io import write_json
from prcontact.robot.parameters import RobotParameters
from prcontact.sim.realism import PUBLISHED, detection_figures, termination_figures
from prcontact.sim.runner import load_inputs, run_campaign

FIGURES_FILE = "real_robot.json"


def true_class_reaction(event) -> str:
    """The reaction of a contact's true class (IROS 2023 reacts as a right classifier
    would).

    Parameters
    ----------
    event : pandas.Series
        An events row (``contact_type``, ``chain`` 0-based).

    Returns
    -------
    str
        The retraction for a collision, the clamped chain's opening else.
    """
    if event["contact_type"] == "collision":
        return RETRACTION
    return OPENINGS[int(event["chain"])]


def real_robot(
    icra: Path,
    iros: Path,
    out: Path,
    robot: RobotParameters,
    models: Path | None = None,
    n_jobs: int = -1,
) -> dict:
    """Run (or resume) both protocols into ``out`` and write their figures.

    Parameters
    ----------
    icra, iros : Path
        The protocols' campaign files.
    out : Path
        Gets ``icra2023/``, ``iros2023/`` (and ``iros2023_evaluation/`` with ``models``)
        and :data:`FIGURES_FILE`.
    robot : RobotParameters
        The model set, for scoring the classifiers.
    models : Path, optional
        Classifiers (``prcontact train``) to score on the IROS protocol's contacts.
    n_jobs : int
        Worker processes of the campaigns.

    Returns
    -------
    dict
        ``published`` and, per protocol, :func:`~prcontact.sim.realism.detection_figures`
        (ICRA) or :func:`~prcontact.sim.realism.termination_figures` (IROS, with the
        classifiers' ``collision_vs_clamping`` and ``clamped_chain`` where scored).
    """
    run_campaign(icra, out / "icra2023", n_jobs=n_jobs, progress=False)
    run_campaign(iros, out / "iros2023", n_jobs=n_jobs, progress=False)
    figures = {
        "published": PUBLISHED,
        "icra2023": detection_figures(load_dataset(out / "icra2023")),
        "iros2023": termination_figures(load_dataset(out / "iros2023"), true_class_reaction),
    }
    if models is not None:
        from prcontact.learn.config import TrainingConfig
        from prcontact.pipeline.evaluation import evaluate

        summary = evaluate(
            out / "iros2023",
            robot,
            TrainingConfig(n_jobs=n_jobs),
            out / "iros2023_evaluation",
            load_inputs(iros).bench.stack.reactions,
            models=models,
            progress=False,
        )
        acc = summary["accuracy"]["all"]
        figures["iros2023"]["collision_vs_clamping"] = [acc["collision"], acc["clamping"]]
        figures["iros2023"]["clamped_chain"] = [acc["chain_confusion"][j][j] for j in range(3)]
    write_json(out / FIGURES_FILE, figures)
    return figures
