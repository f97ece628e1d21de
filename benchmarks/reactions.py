"""Relief of each reaction variant, started at detection, on the campaign's contacts.

Run: ``.venv/bin/python benchmarks/reactions.py [--quick] [--n-jobs 2]``. Each run of the
default campaign is simulated up to the stack's detection; there the closed loop is forked
once per variant (a reaction with its settings overridden), and each branch runs for the
campaign's counterfactual duration. It prints, per true contact
type and variant, :func:`prcontact.safety.relief.relief_table`: freed within 130 ms (the
real robot's figure) and 300 ms of detection, the release time's median, 90th percentile
and maximum, harm beyond zero-g's branch, rises against the decision-instant force,
shortened motions, watchdog stops; the zero-g branch (its variant empty) is the
reference. The path retraction runs on clampings too: it is a candidate fallback, the
reaction of a robot that cannot tell collision from clamping. This is how the defaults of
``[reactions]`` in ``configs/stack.toml`` and the monitor's fallback were chosen (the
issue notes give the figures); the campaign's counterfactuals give the same figures for
the defaults in the report. ``--match TEXT`` runs the variants whose name has TEXT.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import pandas as pd
from joblib import Parallel, delayed

from prcontact.control.config import MotionLimits
from prcontact.control.reactions import Action, reaction_for
from prcontact.errors import PlantError
from prcontact.safety.relief import relief_table
from prcontact.sim.bench import ClosedLoop
from prcontact.sim.branches import run_branch
from prcontact.sim.campaign import catalogue
from prcontact.sim.runner import load_inputs

CAMPAIGN = Path(__file__).resolve().parents[1] / "configs" / "campaign.toml"


def limits(velocity: float, acceleration: float, jerk: float) -> MotionLimits:
    """Translational limits (m/s, m/s^2, m/s^3); the rotation's scaled as the stack's."""
    return MotionLimits(
        (velocity, velocity, 6.0 * velocity),
        (acceleration, acceleration, 4.0 * acceleration),
        (jerk, jerk, 4.0 * jerk),
    )


PROFILES = {
    "0.5 m/s, 10 m/s^2, 500 m/s^3": limits(0.5, 10.0, 500.0),
    "0.75 m/s, 20 m/s^2, 1000 m/s^3": limits(0.75, 20.0, 1000.0),
    "1 m/s, 30 m/s^2, 1000 m/s^3": limits(1.0, 30.0, 1000.0),
    "1 m/s, 30 m/s^2, 3000 m/s^3": limits(1.0, 30.0, 3000.0),
    "1.5 m/s, 60 m/s^2, 10^4 m/s^3": limits(1.5, 60.0, 1e4),
}
OPENING = {"opening_variant": "chain_joints", "opening_keep": "orientation"}
# the default: at least 0.05 m beyond the pose where the estimate rose above 0.3 of the
# threshold (the variants named "onset" or "no onset" change it)
RETRACTION = {"retraction_direction": "path", "retraction_distance": 0.1}
# name -> (reaction: "class" for the clamped chain's opening, or "retraction" on every
# contact; overrides of
# [reactions] in configs/stack.toml); zero-g (variant "") is the reference
VARIANTS = {
    **{
        f"opening, {name}, {start}": ("class", {**OPENING, "opening": lim, "start": start})
        for name, lim in PROFILES.items()
        for start in ("moving", "at_rest")
    },
    **{
        f"path retraction 0.1 m, {name}, {start}": (
            "retraction",
            {**RETRACTION, "retraction": lim, "start": start},
        )
        for name, lim in PROFILES.items()
        for start in ("moving", "at_rest")
    },
    "opening qp 0.3 rad, 1 m/s, 30 m/s^2, 1000 m/s^3, at_rest": (
        "class",
        {
            **OPENING,
            "opening_passive_angle": 0.3,
            "opening": PROFILES["1 m/s, 30 m/s^2, 1000 m/s^3"],
            "start": "at_rest",
        },
    ),
    "path retraction 0.05 m, 1 m/s, 30 m/s^2, 1000 m/s^3, at_rest": (
        "retraction",
        {
            **RETRACTION,
            "retraction_distance": 0.05,
            "retraction": PROFILES["1 m/s, 30 m/s^2, 1000 m/s^3"],
            "start": "at_rest",
        },
    ),
    **{
        f"path retraction {d:g} m, 1 m/s, 30 m/s^2, 3000 m/s^3, at_rest": (
            "retraction",
            {
                **RETRACTION,
                "retraction_distance": d,
                "retraction": PROFILES["1 m/s, 30 m/s^2, 3000 m/s^3"],
                "start": "at_rest",
            },
        )
        for d in (0.15, 0.2)
    },
    **{
        f"path retraction 0.1 m, {name}, 1 m/s, 30 m/s^2, 3000 m/s^3, at_rest": (
            "retraction",
            {
                **RETRACTION,
                "retraction_onset_level": level,
                "retraction_onset_margin": margin,
                "retraction": PROFILES["1 m/s, 30 m/s^2, 3000 m/s^3"],
                "start": "at_rest",
            },
        )
        for name, level, margin in (
            ("no onset", 0.0, 0.0),
            ("onset 0.3 + 0.03 m", 0.3, 0.03),
            ("onset 0.5 + 0.05 m", 0.5, 0.05),
            ("onset 0.2 + 0.05 m", 0.2, 0.05),
        )
    },
    "joint-torque retraction 0.1 m, 1 m/s, 30 m/s^2, 3000 m/s^3, at_rest": (
        "retraction",
        {
            **RETRACTION,
            "retraction_direction": "joint_torque",
            "retraction": PROFILES["1 m/s, 30 m/s^2, 3000 m/s^3"],
            "start": "at_rest",
        },
    ),
    **{
        f"path retraction 0.1 m, 1 m/s, 30 m/s^2, 3000 m/s^3, at_rest, stiffness {k:g} N/m": (
            "retraction",
            {
                **RETRACTION,
                "retraction": PROFILES["1 m/s, 30 m/s^2, 3000 m/s^3"],
                "start": "at_rest",
                "stiffness": (k, k, 85.0 * k / 2000.0),
            },
        )
        for k in (500.0, 1000.0, 4000.0)
    },
    "force retraction 0.1 m, 1 m/s, 30 m/s^2, 1000 m/s^3, at_rest": (
        "retraction",
        {
            **RETRACTION,
            "retraction_direction": "force",
            "retraction": PROFILES["1 m/s, 30 m/s^2, 1000 m/s^3"],
            "start": "at_rest",
        },
    ),
}


def _one(run, inputs, variants) -> list[dict]:
    loop = ClosedLoop(run.scenario, inputs.model, inputs.plant, inputs.bench)
    cf = inputs.config.counterfactuals
    contact = run.scenario.contact
    try:
        while loop.k < loop.n:
            out = loop.step()
            if out.contact and loop.plant.contact_points[0] > 0:
                break
        else:
            return []
    except PlantError:
        return []
    clamping = contact.kind == "clamping"
    own = (
        reaction_for(Action.STRUCTURE_OPENING, contact.chain)
        if clamping
        else reaction_for(Action.RETRACTION)
    )
    rows = []
    base = loop.stack.config
    for name, spec in {**variants, "": None}.items():
        if spec is None:
            r = reaction_for(Action.ZERO_G)
        else:
            which, overrides = spec
            if which == "class" and not clamping:
                continue  # the collision's own reaction is the retraction: its rows
            r = own if which == "class" else reaction_for(Action.RETRACTION)
            loop.stack.config = replace(base, reactions=replace(base.reactions, **overrides))
        outcome = run_branch(loop, r, cf)
        loop.stack.config = base
        rows.append(
            {
                "event_id": run.event_id,
                "decision": 0,
                # the openings of all chains in one row of the summary
                "reaction": r.name.rstrip("123").rstrip("_"),
                "variant": name,
                **outcome.row(cf.margin, loop.iso_limit),
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(CAMPAIGN))
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument("--kind", choices=("collision", "clamping"), default=None)
    parser.add_argument("--match", default="", help="only the variants whose name has this")
    parser.add_argument("--out", default=None, help="write the per-branch table (Parquet)")
    args = parser.parse_args()
    inputs = load_inputs(args.config, quick=args.quick)
    runs = catalogue(inputs.config, inputs.plant, inputs.bench)
    if args.kind:
        runs = [r for r in runs if r.scenario.contact.kind == args.kind]
    variants = {k: v for k, v in VARIANTS.items() if args.match in k}
    rows = Parallel(n_jobs=args.n_jobs)(delayed(_one)(r, inputs, variants) for r in runs)
    frame = pd.DataFrame([row for r in rows for row in r])
    if args.out:
        frame.to_parquet(args.out)
    events = pd.DataFrame(
        {
            "event_id": [r.event_id for r in runs],
            "contact_type": [r.scenario.contact.kind for r in runs],
        }
    )
    table = relief_table(events, frame, inputs.config.counterfactuals.margin)
    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 20)
    pd.set_option("display.max_colwidth", 70)
    print(
        f"{len(runs)} runs, {frame['event_id'].nunique()} detected contacts; branches of "
        f"{inputs.config.counterfactuals.duration:g} s from detection; shares in %"
    )
    shown = table[["contact_type", "reaction", "variant", "branches"]].copy()
    for c in ("freed_0.13s", "freed_0.3s", "harmful", "raised_vs_decision", "shortened"):
        shown[f"{c} %"] = (100 * table[c]).round(1)
    for c in ("release_p50", "release_p90", "release_max"):
        shown[f"{c} ms"] = (1e3 * table[c]).round(0)
    shown["failed"] = table["failed"]
    print(shown.to_string(index=False))


if __name__ == "__main__":
    main()
