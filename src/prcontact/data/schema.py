"""The columns of the dataset's three tables, their types, and their validation.

``samples``: one row per 1 kHz tick of a contact event, from ``pre_contact`` before the
first contact until the contact ends (plus ``after_release``) or the recording window
after detection closes. ``events``: one row per contact event. ``counterfactuals``: one
row per event, decision instant after detection and reaction. docs/campaigns.md lists every
column with its meaning and unit; :func:`schema_table` prints them.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from prcontact.control.interface import IMU_AXES
from prcontact.errors import DatasetError

AXES = ("x", "y", "phi")
CHAINS = ("1", "2", "3")


def log_columns() -> dict[str, str]:
    """Names and meanings of the columns of a 1 kHz log
    (:class:`prcontact.sim.recording.ScenarioLog`; the samples table has them too).

    Returns
    -------
    dict of str to str
        Column name to description (unit).
    """
    cols = {"t": "time (s)"}
    for c in CHAINS:
        cols[f"qa_{c}"] = f"measured active joint angle of chain {c} (rad)"
        cols[f"qp_{c}"] = f"measured passive joint angle of chain {c} (rad)"
        cols[f"tau_meas_{c}"] = f"measured motor torque of chain {c} (N m)"
        cols[f"tau_cmd_{c}"] = f"commanded motor torque of chain {c} (N m)"
    for a in AXES:
        cols[f"x_hat_{a}"] = f"estimated pose, {a} (m or rad)"
        cols[f"xd_hat_{a}"] = f"estimated twist, {a} (m/s or rad/s)"
        cols[f"x_d_{a}"] = f"desired pose, {a} (m or rad)"
        cols[f"F_ext_hat_{a}"] = f"observer estimate of F_ext, {a} (N or N m)"
        cols[f"x_true_{a}"] = f"true pose, {a} (m or rad)"
        cols[f"F_ext_true_{a}"] = f"true external wrench in platform coordinates, {a} (N or N m)"
    imu = {
        "a_x": "acceleration along its x axis (m/s^2",
        "a_y": "acceleration along its y axis (m/s^2",
        "omega": "rate about the plane's normal (rad/s",
    }
    for axis in IMU_AXES:
        cols[f"imu_{axis}"] = f"measured: the platform IMU's {imu[axis]}; NaN without one)"
    cols.update(
        contact_detected="stack: some |F_ext_hat_i| above its detection threshold",
        hard_limit="stack: some |F_ext_hat_i| above the hard limit",
        mode="stack controller mode (Mode)",
        model_status="stack model status (ModelStatus)",
        contact_force="truth: largest contact-point force on the body part (N)",
        contact_force_total="truth: sum of contact-point forces on the body part (N)",
        contact_points="truth: number of contact points",
        contact_geom="truth: robot body at the largest point (index into robot_geoms, -1 none)",
        contact_kind="truth: 0 no contact, 1 collision, 2 clamping (while touching)",
        contact_chain="truth: clamped chain 0-2 while a clamping touches, else -1",
        contact_point_x="truth: x of the largest contact point (m)",
        contact_point_y="truth: y of the largest contact point (m)",
        iso_ratio="truth: contact_force / ISO/TS 15066 limit (transient for collisions, "
        "quasi-static for clamping)",
    )
    return cols


@dataclass(frozen=True)
class Column:
    """One column: name, kind and whether it may hold NaN.

    Parameters
    ----------
    name : str
        Column name.
    kind : str
        ``float``, ``int``, ``bool`` or ``str`` (stored as a Parquet dictionary column).
    description : str
        Meaning and unit.
    nullable : bool
        Whether NaN is allowed (floats only).
    """

    name: str
    kind: str
    description: str
    nullable: bool = False


_INT_LOG = {
    "mode",
    "model_status",
    "contact_points",
    "contact_geom",
    "contact_kind",
    "contact_chain",
}
_BOOL_LOG = {"contact_detected", "hard_limit"}


def _log_kind(name: str) -> str:
    if name in _BOOL_LOG:
        return "bool"
    return "int" if name in _INT_LOG else "float"


SAMPLES = (
    (Column("event_id", "int", "contact event (row of the events table)"),)
    + tuple(
        Column(name, _log_kind(name), text, nullable=name.startswith("imu_"))
        for name, text in log_columns().items()
    )
    + (
        Column(
            "t_since_detection",
            "float",
            "time since the event's detection (s); NaN if it was never detected",
            nullable=True,
        ),
        Column("after_detection", "bool", "the tick is at or after the detection"),
        Column("configuration", "str", "label: joint-angle configuration"),
        Column("case", "str", "label: collision_<robot body> or clamping_<chain>"),
        Column("contact_type", "str", "label: collision or clamping"),
        Column("chain", "int", "label: clamped chain 0-2, -1 for a collision"),
        Column("target", "str", "label: robot body met (collision) or chain (clamping)"),
        Column("body_part", "str", "label: hand, lower_arm or upper_arm"),
    )
)

EVENTS = (
    Column("event_id", "int", "contact event id (the run's place in the catalogue)"),
    Column("scenario", "str", "scenario name <configuration>__<case>__r<repetition>"),
    Column("configuration", "str", "joint-angle configuration"),
    Column("case", "str", "collision_<robot body> or clamping_<chain>"),
    Column("repetition", "int", "repetition of the case"),
    Column("seed", "int", "seed of the run"),
    Column("contact_type", "str", "collision or clamping"),
    Column("chain", "int", "clamped chain 0-2, -1 for a collision"),
    Column("target", "str", "robot body met (collision) or chain (clamping)"),
    Column("body_part", "str", "hand, lower_arm or upper_arm"),
    Column("contact_point_s", "float", "collision with a link: fraction along it", nullable=True),
    Column("speed", "float", "largest translational speed of the motion (m/s)"),
    Column("stiffness", "float", "translational controller stiffness (N/m)"),
    Column("direction_x", "float", "motion from start to goal, x (m)"),
    Column("direction_y", "float", "motion from start to goal, y (m)"),
    Column("t_contact_planned", "float", "planned contact time (s)", nullable=True),
    Column("t_first_contact", "float", "first contact (s)", nullable=True),
    Column("t_detection", "float", "detection by the stack (s); NaN if never", nullable=True),
    Column("detected", "bool", "the stack detected the contact"),
    Column("detection_delay", "float", "detection minus first contact (s)", nullable=True),
    Column("t_contact_end", "float", "last tick in contact (s)", nullable=True),
    Column("peak_contact_force", "float", "largest contact-point force (N)"),
    Column(
        "iso_limit",
        "float",
        "ISO/TS 15066 limit of the body part (N): transient "
        "for collisions, quasi-static for clamping",
    ),
    Column("peak_iso_ratio", "float", "peak_contact_force / iso_limit"),
    Column("hard_limit_reached", "bool", "the stack's hard limit switched to zero-g"),
    Column("n_samples", "int", "rows in the samples table"),
    Column("n_detected_samples", "int", "rows in contact with the detection flag set"),
    Column(
        "decision",
        "str",
        "the contact monitor's reaction in a closed-loop test (retraction, "
        "structure_opening_<chain 1-3>, zero_g); empty without a monitor or a decision",
    ),
    Column("decision_reason", "str", "why the monitor decided so (MonitorReason); or empty"),
    Column("decision_evidence", "float", "the p(clamping) the decision rests on", nullable=True),
    Column("t_decision", "float", "the monitor's decision (s); NaN if none", nullable=True),
    Column(
        "t_release",
        "float",
        "the contact ends: its force falls below the release level and stays there for "
        "20 ms (s); NaN if not before the recording closed",
        nullable=True,
    ),
    Column("t_wait", "float", "detection -> decision (s)", nullable=True),
    Column("t_free", "float", "detection -> release (s)", nullable=True),
    Column("t_total", "float", "first contact -> release (s)", nullable=True),
    Column(
        "peak_force_after_detection",
        "float",
        "largest contact-point force from the detection on (from the first contact if "
        "never detected) (N)",
        nullable=True,
    ),
    Column(
        "peak_iso_ratio_after_detection",
        "float",
        "peak_force_after_detection / iso_limit",
        nullable=True,
    ),
    Column(
        "impulse_after_detection",
        "float",
        "force-time integral from the detection to the release or the recording's end (N s)",
        nullable=True,
    ),
    Column("recontact", "bool", "the force rose above the release level again after it"),
    Column(
        "failure", "str", "empty, or why the watchdogs stopped the run (then it has no samples)"
    ),
)

COUNTERFACTUALS = (
    Column("event_id", "int", "contact event"),
    Column("decision", "int", "index of the decision instant"),
    Column("t_after_detection", "float", "decision instant after the detection (s)"),
    Column("reaction", "str", "none, or a reaction of prcontact.control.reactions.REACTIONS"),
    Column(
        "variant",
        "str",
        "structure openings: the opening variant (chain_joints, platform_rotation); "
        "empty for the other reactions",
    ),
    Column("force_at_decision", "float", "contact force at the decision instant (N)"),
    Column(
        "peak_force",
        "float",
        "largest contact force from the decision instant over the branch (N)",
        nullable=True,
    ),
    Column("final_force", "float", "contact force at the end of the branch (N)", nullable=True),
    Column("impulse", "float", "contact force integrated over the branch (N s)", nullable=True),
    Column(
        "release_time",
        "float",
        "time from the decision until the contact force falls below the release level "
        "and stays there for 20 ms (the contact ended) (s); NaN if it does not",
        nullable=True,
    ),
    Column("raised_force", "bool", "peak_force > force_at_decision + margin"),
    Column("exceeds_iso_limit", "bool", "peak_force above the ISO/TS 15066 limit"),
    Column("hard_limit", "bool", "the stack's hard limit triggered in the branch"),
    Column(
        "fraction",
        "float",
        "share of the configured reaction motion commanded (less where it was shortened "
        "to stay within reach; 0 none, then the stack fell back); NaN for none and zero_g",
        nullable=True,
    ),
    Column(
        "failure",
        "str",
        "empty, or why the plant's watchdogs stopped the branch (its outcome is unknown)",
    ),
)

TABLES = {"samples": SAMPLES, "events": EVENTS, "counterfactuals": COUNTERFACTUALS}


def conform(frame: pd.DataFrame, table: str) -> pd.DataFrame:
    """Order the columns as the schema and give them their storage types.

    Parameters
    ----------
    frame : pandas.DataFrame
        A table with (at least) the schema's columns.
    table : str
        ``samples``, ``events`` or ``counterfactuals``.

    Returns
    -------
    pandas.DataFrame
        Floats as float64, ints as int64, bools as bool, strings as categories.
    """
    out = {}
    for col in TABLES[table]:
        values = frame[col.name]
        if col.kind == "str":
            out[col.name] = values.astype(str).astype("category")
        elif col.kind == "int":
            out[col.name] = values.astype(np.int64)
        elif col.kind == "bool":
            out[col.name] = values.astype(bool)
        else:
            out[col.name] = values.astype(np.float64)
    return pd.DataFrame(out)


def column_problems(frame: pd.DataFrame, columns: Iterable[Column]) -> list[str]:
    """What is wrong with a table's columns against theirs.

    Parameters
    ----------
    frame : pandas.DataFrame
        The table.
    columns : iterable of Column
        The columns it must have.

    Returns
    -------
    list of str
        The missing columns, the columns of a wrong type and the required columns with
        NaN (empty: none).
    """
    columns = tuple(columns)
    problems = []
    missing = [c.name for c in columns if c.name not in frame.columns]
    if missing:
        problems.append(f"missing columns {missing}")
    wrong, nan = [], []
    for col in columns:
        if col.name not in frame.columns:
            continue
        values = frame[col.name]
        ok = {
            "float": pd.api.types.is_float_dtype(values),
            "int": pd.api.types.is_integer_dtype(values),
            "bool": pd.api.types.is_bool_dtype(values),
            "str": isinstance(values.dtype, pd.CategoricalDtype)
            or pd.api.types.is_string_dtype(values)
            or values.dtype == object,
        }[col.kind]
        if not ok:
            wrong.append(f"{col.name} ({values.dtype}, expected {col.kind})")
        elif col.kind in ("float", "str") and not col.nullable and values.isna().any():
            nan.append(f"{col.name} ({int(values.isna().sum())} rows)")
    if wrong:
        problems.append(f"wrong types: {', '.join(wrong)}")
    if nan:
        problems.append(f"NaN in required columns: {', '.join(nan)}")
    return problems


def validate(frame: pd.DataFrame, table: str, source: str) -> None:
    """Check columns, types and NaNs of a loaded table.

    Parameters
    ----------
    frame : pandas.DataFrame
        The table.
    table : str
        Its schema's name.
    source : str
        The file, for the message.

    Raises
    ------
    DatasetError
        Naming the missing columns, the columns of a wrong type and the required columns
        with NaN (:func:`column_problems`).
    """
    problems = column_problems(frame, TABLES[table])
    if problems:
        raise DatasetError(f"{source}: {'; '.join(problems)}")


def check_columns(frame: pd.DataFrame, table: str, source: str) -> None:
    """Check that a table built from a run has the schema's columns and no others, each
    of its kind (:func:`validate`): the builders of the rows and the schema agree.

    Parameters
    ----------
    frame : pandas.DataFrame
        The table, as built (before :func:`conform`).
    table : str
        Its schema's name.
    source : str
        What built it, for the message.

    Raises
    ------
    DatasetError
        Naming the columns that are not in the schema, or as :func:`validate`.
    """
    names = {c.name for c in TABLES[table]}
    extra = [name for name in frame.columns if name not in names]
    if extra:
        raise DatasetError(f"{source}: columns {extra} are not in the {table} schema")
    validate(frame, table, source)


def schema_table() -> str:
    """The schema as Markdown tables (those of docs/campaigns.md).

    Returns
    -------
    str
        One table per dataset table.
    """
    parts = []
    for name, columns in TABLES.items():
        parts.append(f"`{name}.parquet`\n\n| column | type | meaning |\n|---|---|---|")
        for c in columns:
            kind = c.kind + (", may be NaN" if c.nullable else "")
            parts.append(f"| `{c.name}` | {kind} | {c.description} |")
        parts.append("")
    return "\n".join(parts)
