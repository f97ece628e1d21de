"""The tables of held-out predictions: where each ``p(clamping)`` comes from, and every
column with its kind and meaning.

``prcontact evaluate`` writes three such tables (:data:`TABLES`): ``predictions`` (one
row per classified sample of every held-out unit), ``inner_predictions`` (out of fold
inside the training units, column ``outer``) and ``draw_predictions`` (the monitor's
networks of each further training draw, column ``draw``). Each probability source
(:data:`SOURCES`) names its column, the column of its members' spread and the model
files with which the monitor computes it on the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from prcontact.data.schema import Column, column_problems, log_columns
from prcontact.errors import DatasetError
from prcontact.monitor.networks import F_EXT_HAT, P_CHAIN, X_HAT


@dataclass(frozen=True)
class Source:
    """One source of ``p(clamping)``: a contact-type network, its deep ensemble or a
    recalibration of it.

    Parameters
    ----------
    name : str
        ``paper`` for the paper's network, else the suffix of its column.
    description : str
        What gives the probability.
    network : str
        The contact-type network behind it (a name of
        :data:`~prcontact.learn.training.SEARCHED`).
    ensemble : bool
        The mean of the network's deep ensemble.
    spread : str or None
        The column of the ensemble members' standard deviation.
    model_file : str or None
        The model file (for an ensemble: of its members, ``{}`` the member's number
        from 1) that ``prcontact train`` writes for the monitor; None where the source
        is evaluated offline only.
    """

    name: str
    description: str
    network: str
    ensemble: bool = False
    spread: str | None = None
    model_file: str | None = None

    @property
    def column(self) -> str:
        """Its column of the prediction tables."""
        return "p_clamping" if self.name == "paper" else f"p_clamping_{self.name}"

    @property
    def on_monitor(self) -> bool:
        """Whether the 1 kHz monitor can compute it (its model files are exported)."""
        return self.model_file is not None

    def model_files(self, members: int) -> tuple[str, ...] | None:
        """The model files with which the monitor computes it (its ``contact_models``).

        Parameters
        ----------
        members : int
            ``ensemble_members`` of the training.

        Returns
        -------
        tuple of str or None
            File names in the models directory; None where the monitor cannot run it.
        """
        if self.model_file is None:
            return None
        if self.ensemble:
            return tuple(self.model_file.format(m) for m in range(1, members + 1))
        return (self.model_file,)


TIME_COURSE_MEMBER = "contact_type_time_course_member_{}.json"
"""The model file of each member of the time-course ensemble (numbered from 1)."""

SOURCES: dict[str, Source] = {
    s.name: s
    for s in (
        Source(
            "paper",
            "the paper's network (F_ext_hat only)",
            "contact_type",
            model_file="contact_type.json",
        ),
        Source(
            "ensemble",
            "the mean of the paper network's deep ensemble",
            "contact_type",
            ensemble=True,
            spread="ensemble_std",
        ),
        Source(
            "time_course",
            "the network that also sees the contact's time course and the pose",
            "contact_type_time_course",
            model_file="contact_type_time_course.json",
        ),
        Source(
            "time_course_ensemble",
            "the mean of the time-course network's deep ensemble",
            "contact_type_time_course",
            ensemble=True,
            spread="ensemble_time_course_std",
            model_file=TIME_COURSE_MEMBER,
        ),
        Source(
            "temperature",
            "the paper's network after temperature scaling on the training units' "
            "samples the fit left out",
            "contact_type",
        ),
    )
}
"""Every probability source, by name."""

MONITOR_SOURCE = SOURCES["time_course_ensemble"]
"""What the 1 kHz monitor classifies with by default."""

# the sources that are networks' outputs (temperature scaling is fitted on the held-out
# table alone, with the training units' calibration samples)
_NETWORKS = tuple(s for s in SOURCES.values() if s.name != "temperature")


def network_sources(network: str) -> tuple[Source, Source]:
    """The sources of a contact-type network's own output and of its deep ensemble.

    Parameters
    ----------
    network : str
        A contact-type network of :data:`~prcontact.learn.training.SEARCHED`.

    Returns
    -------
    tuple of Source
        The network's, its ensemble's.
    """
    found = [s for s in _NETWORKS if s.network == network]
    (single,) = (s for s in found if not s.ensemble)
    (ensemble,) = (s for s in found if s.ensemble)
    return single, ensemble


def conformal_columns(prefix: str) -> tuple[str, str]:
    """The columns of the class-conditional conformal p-values of collision and clamping
    that :func:`prcontact.safety.certify.add_conformal_p_values` adds.

    Parameters
    ----------
    prefix : str
        Their prefix: a conformal family's name.

    Returns
    -------
    tuple of str
        The p-value columns of collision and of clamping.
    """
    return f"{prefix}_p_collision", f"{prefix}_p_clamping"


def source_of(column: str) -> Source:
    """The source whose column this is.

    Parameters
    ----------
    column : str
        A probability column of the prediction tables.

    Returns
    -------
    Source

    Raises
    ------
    KeyError
        For a column that is no source's (the message lists theirs).
    """
    for s in SOURCES.values():
        if s.column == column:
            return s
    theirs = [s.column for s in SOURCES.values()]
    raise KeyError(f"{column!r} is no probability source's; theirs: {theirs}")


_STATE = log_columns()
# what every prediction table starts with (prcontact.learn.predictions.prediction_frame)
COMMON = (
    Column("sample", "int", "row of the samples table"),
    Column("event_id", "int", "contact event (row of the events table)"),
    Column(
        "configuration",
        "str",
        "the held-out unit (configuration or block of them); with trained model files "
        "the sample's configuration",
    ),
    Column("t_since_detection", "float", "time since the event's detection (s)"),
    Column("contact_type", "str", "truth: collision or clamping"),
    Column("chain", "int", "truth: clamped chain 0-2, -1 for a collision"),
    *(
        Column(name, "float", f"the chain network's p(chain {j})")
        for j, name in enumerate(P_CHAIN)
    ),
    *(Column(name, "float", f"the tick's {_STATE[name]}") for name in (*F_EXT_HAT, *X_HAT)),
)
_PROBABILITIES = tuple(
    column
    for s in _NETWORKS
    for column in (
        Column(s.column, "float", f"p(clamping) of {s.description}"),
        *(
            (Column(s.spread, "float", "standard deviation of its members' p(clamping)"),)
            if s.spread
            else ()
        ),
    )
)
_TEMPERATURE = Column(
    SOURCES["temperature"].column, "float", f"p(clamping) of {SOURCES['temperature'].description}"
)
_POSE = Column(
    "pose_configuration", "str", "with blocks as held-out units: the sample's configuration"
)
_UNFAMILIARITY = Column(
    "unfamiliarity",
    "float",
    "share of the training samples with a higher density under a Gaussian mixture of "
    "the standardised features",
)


@dataclass(frozen=True)
class PredictionTable:
    """The columns one prediction table may have, and those it must have.

    Attributes
    ----------
    columns : tuple of Column
        Every column it may have, in the order it is written.
    required : tuple of str
        Those it always has.
    """

    columns: tuple[Column, ...]
    required: tuple[str, ...]


_REQUIRED = tuple(c.name for c in COMMON)
TABLES = {
    "predictions": PredictionTable(
        (*COMMON, _POSE, *_PROBABILITIES, _TEMPERATURE, _UNFAMILIARITY),
        (*_REQUIRED, "p_clamping"),
    ),
    "inner_predictions": PredictionTable(
        (
            *COMMON,
            _POSE,
            *_PROBABILITIES,
            Column("outer", "str", "the held-out unit whose training units these are"),
        ),
        (*_REQUIRED, "p_clamping", "outer"),
    ),
    "draw_predictions": PredictionTable(
        (
            *COMMON,
            Column(MONITOR_SOURCE.column, "float", f"p(clamping) of {MONITOR_SOURCE.description}"),
            Column("draw", "int", "the further training draw, from 1"),
        ),
        (*_REQUIRED, MONITOR_SOURCE.column, "draw"),
    ),
}
"""The tables of predictions ``prcontact evaluate`` writes, by name."""


def _problems(frame: pd.DataFrame, table: str) -> list[str]:
    schema = TABLES[table]
    present = [c for c in schema.columns if c.name in schema.required or c.name in frame]
    return column_problems(frame, present)


def validate_predictions(frame: pd.DataFrame, table: str, source: str) -> None:
    """Check that a prediction table read from an evaluation has its required columns,
    and every column of the schema it has of its kind (no NaN).

    Parameters
    ----------
    frame : pandas.DataFrame
        The table.
    table : str
        A name of :data:`TABLES`.
    source : str
        The file, for the message.

    Raises
    ------
    DatasetError
        Naming the missing columns and those of a wrong type or with NaN, and the fix.
    """
    problems = _problems(frame, table)
    if problems:
        raise DatasetError(f"{source}: {'; '.join(problems)}; run prcontact evaluate again")


def check_prediction_columns(frame: pd.DataFrame, table: str, source: str) -> None:
    """Check a prediction table as the evaluation built it: its required columns, each
    column of its kind, none outside the schema.

    Parameters
    ----------
    frame : pandas.DataFrame
        The table, as built.
    table : str
        A name of :data:`TABLES`.
    source : str
        What built it, for the message.

    Raises
    ------
    DatasetError
        Naming the columns that are not in the schema, missing, of a wrong type or with
        NaN.
    """
    names = {c.name for c in TABLES[table].columns}
    extra = [name for name in frame.columns if name not in names]
    problems = _problems(frame, table)
    if extra:
        problems.insert(0, f"columns {extra} are not in the {table} schema")
    if problems:
        raise DatasetError(f"{source}: {'; '.join(problems)}")
