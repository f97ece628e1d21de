"""The report's first screen: what happened to the people. The closed-loop test (the
trained monitor deciding live on configurations it has never seen) beside the policies
scored offline on the held-out blocks, the seed paper and the real robot."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from prcontact.data.outcome import REAL_ROBOT_RELEASE, RELEASE_WITHIN
from prcontact.data.results import ResultFolder
from prcontact.data.store import load_dataset
from prcontact.errors import DatasetError
from prcontact.io import read_json
from prcontact.report.blocks import _Block, pct
from prcontact.report.evaluation_figures import save_figure
from prcontact.safety.outcome import OUTCOME_POLICY, outcome_table, release_summary

LIVE = "closed-loop test: the recommended monitor, live"
LIVE_OUTCOME = "closed-loop test: the outcome policy, live"
# what the real robot published (docs/sources.md): every contact ended within 130 ms on
# the IMES 3-RRR (IROS 2023); 72 contacts at up to 1.5 m/s ended within 25-275 ms, below
# the ISO/TS 15066 limits (SafePR, T-RO 2026)
REAL_ROBOT = (
    "the real robot (IROS 2023; SafePR, T-RO 2026)",
    "every contact",
    "100 %",
    "(25-275 ms, SafePR)",
    "below the limits",
)
SEED_PAPER = (
    "the seed paper (its labels only)",
    "—",
    "not reported",
    "not reported",
    "DFCR, LDFCR: shares of dangerous reactions",
)


def save_release_figure(curves: dict[str, np.ndarray], out_dir: Path) -> list[Path]:
    """The distribution of the time from detection to release per policy, with the real
    robot's 130 ms; contacts never released keep a curve below 100 %. PNG and SVG.

    Parameters
    ----------
    curves : dict of str to numpy.ndarray
        Per policy, detection -> release of each contact (s; NaN: never released).
    out_dir : Path
        Where ``release_times.png`` and ``.svg`` go.

    Returns
    -------
    list of Path
        The written files.
    """
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    for k, (label, t_free) in enumerate(curves.items()):
        t = np.sort(1e3 * np.asarray(t_free, dtype=float))
        t = t[np.isfinite(t)]
        share = 100 * np.arange(1, len(t) + 1) / max(len(t_free), 1)
        style = (
            {"color": "k", "lw": 2.0}
            if label == LIVE
            else {"lw": 1.3, "ls": "-" if k % 2 else "--"}
        )
        ax.step(
            np.r_[0.0, t],
            np.r_[0.0, share],
            where="post",
            label=f"{label} ({len(t_free)})",
            **style,
        )
    ax.axvline(1e3 * REAL_ROBOT_RELEASE, color="tab:red", ls=":", lw=1.2)
    ax.text(
        1e3 * REAL_ROBOT_RELEASE,
        3,
        "the real robot: every contact ",
        fontsize=8,
        color="tab:red",
        ha="right",
    )
    ax.set_xlim(0, 500)
    ax.set_ylim(0, 101)
    ax.set_xlabel("time from detection to release (ms)")
    ax.set_ylabel("contacts released (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return save_figure(fig, out_dir, "release_times")


def _people(
    closed_loop_dir: Path | None, compare_dir: Path | None, figure_dir: Path
) -> list[_Block]:
    curves: dict[str, np.ndarray] = {}
    rows = []
    live = None
    if closed_loop_dir is not None:
        live = _live_row(Path(closed_loop_dir), LIVE, _draws(Path(closed_loop_dir)), rows, curves)
        outcome_policy = Path(closed_loop_dir) / OUTCOME_POLICY
        if (outcome_policy / "events.parquet").is_file():
            _live_row(outcome_policy, LIVE_OUTCOME, {}, rows, curves)
    offline = None
    compared = ResultFolder(compare_dir, "compare") if compare_dir is not None else None
    if compared is not None and compared.has("policy_outcomes"):
        offline = compared.table("policy_outcomes")
        drawn = compared.table("draws") if compared.has("draws") else None
        for label, group in offline.groupby("policy", sort=False):
            t_free = group["t_free"].to_numpy(dtype=float)
            curves[f"offline: {label}"] = t_free
            s = release_summary(t_free)
            spread = _offline_draws(drawn, label)
            rows.append(
                (
                    f"offline, held-out blocks: {label}",
                    str(len(group)),
                    pct(s["released_130ms"]) + spread.get("released_130ms", ""),
                    pct(s["released_300ms"]) + spread.get("released_300ms", ""),
                    f"harmed {100 * group['harmed'].mean():.2f} %" + spread.get("harmed", ""),
                )
            )
    rows += [REAL_ROBOT, SEED_PAPER]
    blocks = [
        _Block("h2", "What happened to the people"),
        _Block(
            "p",
            "How soon each contact ended after its detection, and how hard it pressed. "
            "*Released*: the contact force fell below the release level (5 N) and stayed "
            "there for 20 ms. The closed-loop test runs the trained monitor (the settings "
            "this run recommends) live in every run of a test campaign, on configurations "
            "and draws the training campaign does not have, as a real robot is tested; the "
            "offline rows read each decision's counterfactual branch on the held-out "
            "blocks of the training campaign (harmed: the reaction run, the fallback's "
            "included, pressed harder than zero-g would, or over the ISO/TS 15066 limit). "
            "The real robot ended every contact within 130 ms.",
        ),
        _Block(
            "table",
            header=("who", "contacts", "released 130 ms", "released 300 ms", "force"),
            rows=tuple(rows),
        ),
    ]
    if curves:
        paths = save_release_figure(curves, figure_dir)
        blocks.append(
            _Block("figure", "Time from detection to release per policy.", path=paths[0])
        )
    if live is not None:
        blocks += _by_contact_type(live)
    if compare_dir is not None:
        blocks += _shipped(Path(compare_dir))
    return blocks


def _live_row(
    directory: Path, label: str, spread: dict[str, str], rows: list, curves: dict
) -> pd.DataFrame:
    """A closed-loop campaign's row of the first table and its release times (added to
    ``rows`` and ``curves``); its outcome table."""
    events = load_dataset(directory).events
    table = outcome_table(events)
    ok = events[(events["failure"].astype(str) == "") & events["detected"].astype(bool)]
    curves[label] = ok["t_free"].to_numpy(dtype=float)
    everything = table[table["contact_type"] == "all"].iloc[0]
    rows.append(
        (
            label,
            f"{len(ok)} of {int(everything['contacts'])} detected",
            pct(everything["released_130ms"]) + spread.get("released_130ms", ""),
            pct(everything["released_300ms"]) + spread.get("released_300ms", ""),
            f"{int(everything['over_iso_limit'])} over the limit (largest peak "
            f"{everything['peak_iso_ratio_max']:.2f} of it)",
        )
    )
    return table


def _offline_draws(drawn: pd.DataFrame | None, label: str) -> dict[str, str]:
    """The range of a policy's offline figures over the training draws (compare's
    ``draws`` table), as `` (a-b over n draws)``; empty without it."""
    if drawn is None:
        return {}
    rows = drawn[drawn["policy"] == label]
    if rows["draw"].nunique() < 2:
        return {}
    n = rows["draw"].nunique()
    out = {
        c: f" ({pct(rows[c].min())}-{pct(rows[c].max())} over {n} training draws)"
        for c in ("released_130ms", "released_300ms")
    }
    low, high = 100 * rows["harmed"].min(), 100 * rows["harmed"].max()
    out["harmed"] = f" ({low:.2f}-{high:.2f} % over {n} training draws)"
    return out


def _draws(closed_loop_dir: Path) -> dict[str, str]:
    """The range of the closed-loop figures over the training draws, as `` (a-b over n
    draws)`` per column; empty without draws."""
    path = closed_loop_dir / "draws.csv"
    if not path.is_file():
        return {}
    every = pd.read_csv(path)
    every = every[every["contact_type"] == "all"]
    if every["draw"].nunique() < 2:
        return {}
    n = every["draw"].nunique()
    return {
        c: f" ({pct(every[c].min())}-{pct(every[c].max())} over {n} training draws)"
        for c in ("released_130ms", "released_300ms", "never_released")
    }


def _by_contact_type(table: pd.DataFrame) -> list[_Block]:
    within = [f"released_{round(w * 1e3)}ms" for w in RELEASE_WITHIN]
    rows = tuple(
        (
            str(r["contact_type"]),
            str(int(r["contacts"])),
            pct(r["detected"]),
            f"{1e3 * r['t_detect_p50']:.0f} ms",
            *(pct(r[c]) for c in within),
            pct(r["never_released"]),
            f"{1e3 * r['t_free_max']:.0f} ms" if np.isfinite(r["t_free_max"]) else "never",
            f"{r['peak_iso_ratio_max']:.2f}",
            pct(r["retraction"]) + " / " + pct(r["structure_opening"]) + " / " + pct(r["zero_g"]),
        )
        for _, r in table.iterrows()
    )
    return [
        _Block("h3", "The closed-loop test by contact type"),
        _Block(
            "p",
            "Detection from the first contact (median); release shares among the detected "
            "contacts; the peak after detection against the body region's ISO/TS 15066 "
            "limit (quasi-static for clampings, transient for collisions); the decisions.",
        ),
        _Block(
            "table",
            header=(
                "contact",
                "contacts",
                "detected",
                "detection (median)",
                "released 130 ms",
                "released 300 ms",
                "never released",
                "slowest release",
                "peak / ISO limit (max)",
                "retracted / opened / zero-g",
            ),
            rows=rows,
        ),
    ]


def _shipped(compare_dir: Path) -> list[_Block]:
    path = compare_dir / "shipped.json"
    if not path.is_file():
        return []
    check = read_json(path, DatasetError, "run prcontact reproduce again (it writes the file)")
    if not check["differences"]:
        text = (
            f"The shipped monitor file ({check['shipped']}) is this run's recommendation "
            f"({check['recommended']})."
        )
    else:
        text = (
            f"The shipped monitor file ({check['shipped']}) is not this run's "
            f"recommendation ({check['recommended']}): " + "; ".join(check["differences"]) + "."
        )
    return [_Block("p", text)]


__all__ = ["save_release_figure"]
