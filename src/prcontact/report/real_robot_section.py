"""The report's table of the real robot against the bench: the published figures
(docs/sources.md) beside those of their protocols replayed
(:func:`prcontact.pipeline.real_robot.real_robot`)."""

from __future__ import annotations

import math
from pathlib import Path

from prcontact.errors import DatasetError
from prcontact.io import read_json
from prcontact.report.blocks import _Block, pct

TOLERANCE = 0.2
"""A bench figure more than this far from the real robot's (relative) is a gap to explain."""

# what is known of a gap's cause, by row (the issue notes give the measurements)
WHY = {
    "detection": "the slowest are collisions whose force stays near the threshold on a "
    "body part that gives way: the momentum observer's first-order lag",
    "estimation clamping": "140-160 ms after the touch a clamping's force is still "
    "rising, and the momentum observer lags a ramp by its rate over K_o",
    "terminated clamping": "the opening by the platform's rotation (IROS 2023's) turns a "
    "clamped chain's passive joint by little on this bench; the chain-joint opening, the "
    "stack's default, frees them",
    "clamped chain": "the bench's clampings hold one hand in one chain's wedge, with no "
    "second contact and an exact model of the robot: cleaner than the real robot's",
}


def _ms(value: float) -> str:
    return f"{value:.0f} ms" if math.isfinite(value) else "none released"


def _excess(bench: float, real: float) -> float:
    return abs(bench - real) / real


def _outside(low: float, high: float, real: tuple[float, float]) -> float:
    """How far ``[low, high]`` reaches beyond the range ``real`` (relative)."""
    lo, hi = real
    return max((high - hi) / hi, (lo - low) / lo, 0.0)


def comparison_rows(figures: dict) -> list[tuple[str, str, str, str, float]]:
    """The table's rows: key, figure, the real robot's, the bench's and their relative
    gap.

    Parameters
    ----------
    figures : dict
        The contents of ``real_robot.json``.

    Returns
    -------
    list of tuple
        ``(key, figure, real robot, bench, gap)``; the gap is NaN where the bench has
        no figure.
    """
    published, rows = figures["published"], []
    icra, iros = figures["icra2023"], figures["iros2023"]
    d = icra["detection_ms"]
    lo, hi = published["detection_ms"]
    rows.append(
        (
            "detection",
            "detection from the first contact (ICRA 2023, 0.4-0.9 m/s)",
            f"{lo:.0f}-{hi:.0f} ms",
            f"{d['min']:.0f}-{d['max']:.0f} ms (median {d['median']:.0f}, p95 {d['p95']:.0f}); "
            f"{d['not_detected']} of {d['touched']} not detected",
            _outside(d["min"], d["max"], published["detection_ms"]),
        )
    )
    real_error = published["estimation_error_N"]
    for kind, error in icra["estimation_error_rms_N"].items():
        rows.append(
            (
                f"estimation {kind}",
                f"force estimation error, {kind}s (ICRA 2023)",
                f"about {real_error:.0f} N",
                f"{error:.1f} N RMS",
                _excess(error, real_error),
            )
        )
    within = 1e3 * published["terminated_within_s"]
    for kind, t in iros["termination"].items():
        rows.append(
            (
                f"terminated {kind}",
                f"{kind}s terminated within {within:.0f} ms (IROS 2023)",
                "all",
                f"{pct(t['terminated_130ms'], 0)} of {t['contacts']} (median "
                f"{_ms(t['release_median_ms'])}, never {t['never']})",
                1.0 - t["terminated_130ms"],
            )
        )
    peak = iros["peak_force_N"]
    rows.append(
        (
            "peak",
            "peak force of the fastest collisions (IROS 2023)",
            f"{published['peak_force_N']:.0f} N at 0.37 m/s",
            f"largest {peak['max']:.0f} N (median {peak['median']:.0f} N) at 0.33-0.42 m/s "
            f"({peak['contacts']} contacts)",
            _excess(peak["max"], published["peak_force_N"]),
        )
    )
    for key, name, figure in (
        ("classes", "collision_vs_clamping", "collision vs clamping, per class (IROS 2023)"),
        ("clamped chain", "clamped_chain", "clamped chain 1 / 2 / 3 (IROS 2023)"),
    ):
        rows.append((key, figure, *_scores(iros.get(name), published[name])))
    return rows


def _scores(bench: list[float] | None, real: tuple[float, ...]) -> tuple[str, str, float]:
    """The real robot's and the bench's shares, and the largest relative gap among them
    (NaN where the bench scored none)."""
    shown = "not scored" if bench is None else " / ".join(pct(v) for v in bench)
    gap = (
        math.nan if bench is None else max(_excess(b, r) for b, r in zip(bench, real, strict=True))
    )
    return " / ".join(pct(v) for v in real), shown, gap


def gap_cause(key: str, gap: float) -> str:
    """What is known of a row's gap: empty within :data:`TOLERANCE`, its cause from
    :data:`WHY` above it, else "not yet explained"; "n/a" without a bench figure.

    Parameters
    ----------
    key : str
        The row's key (:func:`comparison_rows`).
    gap : float
        Its relative gap.

    Returns
    -------
    str
        The text of the table's "why" column.
    """
    if not gap > TOLERANCE:
        return "" if math.isfinite(gap) else "n/a"
    return WHY.get(key, "not yet explained")


def real_robot_blocks(real_robot_dir: Path | None) -> list[_Block]:
    """The section "The real robot against the bench", if its figures exist.

    Parameters
    ----------
    real_robot_dir : Path or None
        Holds ``real_robot.json``.

    Returns
    -------
    list of _Block
        Heading, text and table; none without the file.
    """
    path = None if real_robot_dir is None else Path(real_robot_dir) / "real_robot.json"
    if path is None or not path.is_file():
        return []
    rows = comparison_rows(
        read_json(path, DatasetError, "run prcontact reproduce again (it writes the file)")
    )
    return [
        _Block("h2", "The real robot against the bench"),
        _Block(
            "p",
            "The published experiments' protocols replayed on the bench "
            "(configs/icra2023.toml: zero-g as the reaction, the authors' detector; "
            "configs/iros2023.toml: the retraction along the estimated force and the "
            "opening by the platform's rotation, started at detection for the true class, "
            "and the classifiers of this run scored on its contacts). A gap above "
            f"{TOLERANCE:.0%} in either direction is a difference to explain: a bench "
            "better than the real robot is as suspect as a worse one.",
        ),
        _Block(
            "table",
            header=("figure", "real robot", "bench", "gap", "why"),
            rows=tuple(
                (figure, real, bench, pct(gap, 0), gap_cause(key, gap))
                for key, figure, real, bench, gap in rows
            ),
        ),
    ]
