"""The report's event browser: every contact of the dataset in one sortable, filterable
table, each opening its time series, its counterfactual reaction branches and an
animation of the robot, in the self-contained HTML page (no server, no network).

The data travel in the page as one JSON object; the page draws the charts as SVG and
the robot on a canvas. The robot's joint positions are computed here (true pose, inverse
kinematics of the drawn robot) so the page only draws points. Series and animation share
one set of ticks, :data:`SPACING` apart (at most :data:`MOST_TICKS` per event); the
contact force keeps each interval's peak so no collision peak falls between two ticks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.colors import to_hex

from prcontact.data.results import ResultFolder
from prcontact.data.store import Dataset, load_dataset
from prcontact.monitor.config import load_monitor_config
from prcontact.monitor.policy import running_evidence
from prcontact.report.animation import frame_ticks
from prcontact.report.robot_figure import CHAIN_COLOURS
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters

# seconds between two ticks of an event's series and animation frames
SPACING = 0.01
# a longer event is spread over this many ticks
MOST_TICKS = 150
# what the table shows per event: key, header, and whether it sorts as a number
COLUMNS = (
    ("id", "event", True),
    ("configuration", "configuration", False),
    ("block", "block", False),
    ("case", "case", False),
    ("body_part", "body part", False),
    ("speed", "speed (m/s)", True),
    ("delay_ms", "detection delay (ms)", True),
    ("peak_force", "peak force (N)", True),
    ("limit", "ISO limit (N)", True),
    ("peak_ratio", "peak / limit", True),
    ("decision", "decision", False),
    ("waited_ms", "waited (ms)", True),
    ("outcome", "outcome (harm)", False),
)


@dataclass(frozen=True)
class BrowserData:
    """What the event browser shows.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per event, the columns of :data:`COLUMNS` (also written as ``events.csv``).
    payload : dict
        The JSON object the page reads: the table, each event's series, frames and
        branches, the robot's bases and the policy.
    """

    table: pd.DataFrame
    payload: dict


def browser_data(
    dataset_dir: str | Path,
    robot: RobotParameters,
    evaluation_dir: str | Path | None = None,
    compare_dir: str | Path | None = None,
) -> BrowserData:
    """Collect the event browser's data from a campaign and, where given, the held-out
    predictions and the recommended policy's decisions.

    Parameters
    ----------
    dataset_dir : str or Path
        The campaign directory.
    robot : RobotParameters
        The robot drawn (the plant's parameter set).
    evaluation_dir : str or Path, optional
        ``prcontact evaluate``'s output: with ``compare_dir``, its held-out predictions
        give ``p(clamping)`` (of the column the recommended policy decides on) and the
        evidence over time.
    compare_dir : str or Path, optional
        ``prcontact compare``'s output: ``decisions.parquet`` gives each contact's
        decision and outcome, ``monitor.toml`` its thresholds.

    Returns
    -------
    BrowserData
        The table and the page's data.
    """
    data = load_dataset(dataset_dir)
    decisions, policy = _decisions(compare_dir)
    if policy is not None and evaluation_dir is not None:
        # the structure opening the stack runs: the danger tables without a suffix judge it
        summary = ResultFolder(evaluation_dir, "evaluation").json("evaluation")
        policy["opening_variant"] = summary["reactions"]["opening_variant"]
    predictions = _predictions(evaluation_dir, decisions)
    table = _table(data, predictions, decisions)
    model = RobotModel(robot)
    events = data.events.set_index("event_id")
    by_event = {} if predictions is None else dict(list(predictions.groupby("event_id")))
    branches = dict(list(data.counterfactuals.groupby("event_id", observed=True)))
    details = {}
    for event_id, samples in data.samples.groupby("event_id", sort=True, observed=True):
        decided = None
        if decisions is not None and event_id in decisions.index:
            decided = decisions.loc[event_id]
        details[str(event_id)] = _detail(
            samples,
            events.loc[event_id],
            model,
            by_event.get(event_id),
            decided,
            branches.get(event_id, data.counterfactuals.iloc[:0]),
        )
    bases = np.array([leg.base for leg in robot.legs])
    payload = {
        "columns": [{"key": k, "label": label, "number": num} for k, label, num in COLUMNS],
        "events": _records(table),
        "details": details,
        "robot": {
            "bases": _mm(bases).tolist(),
            # the canvas spans the bases' circle and a margin, as the MP4 animations
            "reach": round(1300 * float(np.hypot(bases[:, 0], bases[:, 1]).max())),
            "colours": [to_hex(c) for c in CHAIN_COLOURS],
        },
        "policy": policy,
    }
    return BrowserData(table, payload)


def browser_html(payload: dict) -> str:
    """The event browser as an HTML fragment (its data, markup and script).

    Parameters
    ----------
    payload : dict
        :attr:`BrowserData.payload`.

    Returns
    -------
    str
        A ``<section>`` to place in the report's body.
    """
    # no "<", ">" or "&" in the data block: "</script" or "<!--" in a string would end it or
    # change how the page parses it (JSON reads the escapes as the characters)
    text = json.dumps(payload, separators=(",", ":"), allow_nan=False)
    for char, escape in (("<", "\\u003c"), (">", "\\u003e"), ("&", "\\u0026")):
        text = text.replace(char, escape)
    return (
        '<section id="event-browser">\n'
        f'<script type="application/json" id="event-data">{text}</script>\n'
        f"{MARKUP}\n<style>{_asset('css')}</style>\n<script>{_asset('js')}</script>\n"
        "</section>"
    )


def _asset(suffix: str) -> str:
    """The page's style or script, shipped beside this module."""
    return resources.files(__package__).joinpath(f"event_browser.{suffix}").read_text()


def _decisions(compare_dir) -> tuple[pd.DataFrame | None, dict | None]:
    needed = ("decisions.parquet", "monitor.toml")
    if compare_dir is None or not all((Path(compare_dir) / f).is_file() for f in needed):
        return None, None
    decisions = ResultFolder(compare_dir, "compare").table("decisions").set_index("event_id")
    config = load_monitor_config(Path(compare_dir) / "monitor.toml").decision
    policy = {
        "probability": str(decisions["probability"].iloc[0]),
        "t_low": config.t_low,
        "t_high": config.t_high,
        "deadline_ms": round(1000 * config.deadline),
    }
    return decisions, policy


def _predictions(evaluation_dir, decisions) -> pd.DataFrame | None:
    if evaluation_dir is None or decisions is None:
        return None
    column = str(decisions["probability"].iloc[0])
    columns = ["event_id", "sample", "configuration", "t_since_detection", column]
    p = ResultFolder(evaluation_dir, "evaluation").table("predictions", columns)
    evidence = running_evidence(p[column], p["event_id"], p["t_since_detection"])
    return p.assign(p=p[column].to_numpy(), evidence=evidence)


def _table(data: Dataset, predictions, decisions) -> pd.DataFrame:
    e = data.events.set_index("event_id")
    chain = np.where(e["chain"] >= 0, (e["chain"] + 1).astype(str), "")
    table = pd.DataFrame(
        {
            "id": e.index.to_numpy(),
            "configuration": e["configuration"].astype(str).to_numpy(),
            "block": "",
            "case": e["case"].astype(str).to_numpy(),
            "contact_type": e["contact_type"].astype(str).to_numpy(),
            "chain": chain,
            "body_part": e["body_part"].astype(str).to_numpy(),
            "speed": e["speed"].round(3).to_numpy(),
            "delay_ms": (1000 * e["detection_delay"]).round(0).to_numpy(),
            "peak_force": e["peak_contact_force"].round(1).to_numpy(),
            "limit": e["iso_limit"].round(0).to_numpy(),
            "peak_ratio": e["peak_iso_ratio"].round(2).to_numpy(),
            "decision": np.where(e["detected"], "not classified", "not detected"),
            "waited_ms": np.nan,
            "outcome": "",
        },
        index=e.index,
    )
    if predictions is not None:
        blocks = predictions.groupby("event_id")["configuration"].first().astype(str)
        table.loc[blocks.index, "block"] = blocks
    if decisions is not None:
        d = decisions.loc[decisions.index.intersection(table.index)]
        name = d["reaction"].replace("", "zero-g fallback")
        table.loc[d.index, "decision"] = name
        table.loc[d.index, "waited_ms"] = (1000 * d["waited"]).round(0)
        if "outcome_harm" in d:
            table.loc[d.index, "outcome"] = d["outcome_harm"]
    failed = e["failure"].astype(str) != ""
    table.loc[failed, "decision"] = "failed: " + e.loc[failed, "failure"].astype(str)
    return table.reset_index(drop=True)


def _records(frame: pd.DataFrame) -> list[dict]:
    """Rows as JSON objects, NaN as null."""
    return json.loads(frame.to_json(orient="records"))


def _mm(values: np.ndarray) -> np.ndarray:
    return np.round(1000 * np.asarray(values, dtype=float)).astype(int)


def _rounded(values: np.ndarray, decimals: int) -> list:
    return [None if not np.isfinite(v) else round(float(v), decimals) for v in values]


def _detail(samples, event, model: RobotModel, predictions, decided, branches) -> dict:
    samples = samples.sort_values("t")
    t = samples["t"].to_numpy(float)
    ticks = frame_ticks(t, 1.0, 1.0 / SPACING, MOST_TICKS)
    t0 = float(event["t_first_contact"]) if np.isfinite(event["t_first_contact"]) else t[0]
    force = samples["contact_force"].to_numpy(float)
    # each tick shows the peak since the tick before it, bins (tick_k-1, tick_k], and
    # the last one the peak of what follows it too
    peak = np.maximum.reduceat(np.nan_to_num(force), np.concatenate([[0], ticks[:-1] + 1]))
    F_hat = samples[["F_ext_hat_x", "F_ext_hat_y"]].to_numpy(float)[ticks]
    F_true = samples[["F_ext_true_x", "F_ext_true_y"]].to_numpy(float)[ticks]
    x = samples[["x_true_x", "x_true_y", "x_true_phi"]].to_numpy(float)[ticks]
    angles = model.inverse_kinematics(x)
    E, C = model.elbows(angles.qa), model.coupling_points(x)
    touching = samples["contact_points"].to_numpy()[ticks] > 0
    point = samples[["contact_point_x", "contact_point_y"]].to_numpy(float)[ticks]
    frames = [
        [*_mm(E[k]).ravel().tolist(), *_mm(C[k]).ravel().tolist()]
        + (_mm(point[k]).tolist() if touching[k] else [])
        for k in range(len(ticks))
    ]
    detail = {
        "t": np.round(1000 * (t[ticks] - t0)).astype(int).tolist(),
        "force": _rounded(peak, 1),
        "F_hat": _rounded(np.linalg.norm(F_hat, axis=1), 1),
        "F_true": _rounded(np.linalg.norm(F_true, axis=1), 1),
        "frames": frames,
        "limit": _rounded(np.array([event["iso_limit"]]), 1)[0],
        "detected_ms": _ms_after(event["t_detection"], t0),
        "end_ms": _ms_after(event["t_contact_end"], t0),
        "title": f"event {int(event.name)}: {event['case']}, {event['body_part']}, "
        f"{event['configuration']}, {event['speed']:.2f} m/s",
    }
    if predictions is not None and len(predictions) and np.isfinite(event["t_detection"]):
        at = np.round(1000 * (event["t_detection"] - t0 + predictions["t_since_detection"]))
        series = pd.DataFrame(
            {"ms": at.astype(int), "p": predictions["p"], "ev": predictions["evidence"]}
        )
        series = series.groupby("ms").last().reindex(detail["t"])
        detail["p"] = _rounded(series["p"].to_numpy(), 3)
        detail["evidence"] = _rounded(series["ev"].to_numpy(), 3)
    if decided is not None:
        detail["decision"] = {
            "reaction": decided["reaction"] or "zero-g fallback",
            "at_ms": _ms_after(event["t_detection"] + decided["waited"], t0),
            **{
                k.removeprefix("outcome_"): decided[k]
                for k in decided.index
                if k.startswith("outcome_")
            },
        }
        waited = float(decided["waited"])
    else:
        waited = 0.0
    detail["branches"] = _branches(branches, waited)
    return detail


def _ms_after(t: float, t0: float) -> int | None:
    return round(1000 * (float(t) - t0)) if np.isfinite(t) else None


def _branches(branches: pd.DataFrame, waited: float) -> dict:
    """The reaction branches from the decision instant nearest ``waited`` after detection:
    those the danger labels judged the decision by (:mod:`prcontact.safety.labels`)."""
    if branches.empty:
        return {"at_ms": None, "rows": []}
    instants = np.sort(branches["t_after_detection"].unique())
    at = instants[np.abs(waited - instants).argmin()]
    rows = branches[branches["t_after_detection"] == at]
    table = pd.DataFrame(
        {
            "reaction": rows["reaction"].astype(str),
            "variant": rows["variant"].astype(str),
            "peak": rows["peak_force"].round(1),
            "final": rows["final_force"].round(1),
            "release_ms": (1000 * rows["release_time"]).round(0),
            "over_limit": rows["exceeds_iso_limit"],
            "hard_limit": rows["hard_limit"],
            "failure": rows["failure"].astype(str),
        }
    )
    return {"at_ms": round(1000 * float(at)), "rows": _records(table)}


MARKUP = """<p>Click a column to sort it, type words to filter the events (all must appear in
the row), and click an event for its contact force against the ISO/TS 15066 limit, the
observer's estimate, p(clamping) and the evidence since detection on the held-out
predictions, the decision of the recommended monitor policy (<code>compare/monitor.toml</code>,
one decision per contact, its outcome judged by the harm definition), and what each
counterfactual reaction would have done from the decision instant nearest the decision,
the branches its outcome was judged by (the decided one in bold). The animation shows the
robot at its true pose at a quarter of real time, the red dot the contact point while the
body part touches.</p>
<p class="eb-controls">
<label>Filter <input id="eb-filter" type="search" placeholder="words in any column"></label>
<label>case <select id="eb-case"><option value="">all</option></select></label>
<label>outcome <select id="eb-outcome"><option value="">all</option></select></label>
<span id="eb-count"></span></p>
<div class="eb-wrap"><table id="eb-table"><thead></thead><tbody></tbody></table></div>
<div id="eb-detail" hidden></div>"""
