"""Relief of each reaction variant, started at detection, on the campaign's contacts.

Run: ``.venv/bin/python benchmarks/reactions.py [--quick] [--n-jobs 2]``. Each run of the
default campaign is simulated up to the stack's detection; there the closed loop is forked
once per variant (a reaction of the true contact's class, with settings overridden), and
each branch runs for the campaign's counterfactual duration. It prints, per true contact
type and variant, :func:`prcontact.safety.relief.relief_table` (freed within 0.3 s and by
the end, final force against zero-g's, harm beyond zero-g's branch, rises against the
decision-instant force, shortened motions, watchdog stops), with the zero-g branch (its
variant empty) as the reference. This is how the defaults of ``[reactions]`` in
``configs/stack.toml`` were chosen (see the issue notes); the campaign's counterfactuals
give the same figures for the defaults in the report.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import pandas as pd
from joblib import Parallel, delayed

from prcontact.control.config import MotionLimits
from prcontact.control.reactions import Action, reaction_for
from prcontact.safety.relief import relief_table
from prcontact.sim.bench import ClosedLoop
from prcontact.sim.campaign import catalogue
from prcontact.sim.episode import run_branch
from prcontact.sim.plant import PlantError
from prcontact.sim.runner import load_inputs

FAST = MotionLimits((0.5, 0.5, 3.0), (10.0, 10.0, 40.0), (500.0, 500.0, 2000.0))
SLOW_OPENING = MotionLimits((0.3, 0.3, 1.5), (5.0, 5.0, 20.0), (200.0, 200.0, 800.0))
SLOW_RETRACTION = MotionLimits((0.3, 0.3, 1.0), (5.0, 5.0, 10.0), (200.0, 200.0, 400.0))
CAMPAIGN = Path(__file__).resolve().parents[1] / "configs" / "campaign.toml"
# name -> overrides of [reactions] (configs/stack.toml); "zero_g" and "none" are the references
CLAMPING_VARIANTS = {
    "rotation 10 deg (platform_rotation)": {
        "opening_variant": "platform_rotation",
        "opening": SLOW_OPENING,
    },
    "chain joints, qp 0.1 rad, qa held, position kept": {
        "opening_passive_angle": 0.1,
        "opening_keep": "position",
        "opening": SLOW_OPENING,
    },
    "chain joints, qp 0.1 rad, qa 0.1 rad by tau_ext, position kept": {
        "opening_passive_angle": 0.1,
        "opening_active_angle": 0.1,
        "opening_keep": "position",
        "opening": SLOW_OPENING,
    },
    "chain joints, qp 0.2 rad, qa held, orientation kept, fast": {
        "opening_passive_angle": 0.2,
        "opening_keep": "orientation",
        "opening": FAST,
    },
    "chain joints, qp 0.2 rad, qa 0.02 by tau_ext, orientation kept, fast": {
        "opening_passive_angle": 0.2,
        "opening_active_angle": 0.02,
        "opening_keep": "orientation",
        "opening": FAST,
    },
    "chain joints, qp 0.2 rad, qa 0.05 by tau_ext, orientation kept, fast": {
        "opening_passive_angle": 0.2,
        "opening_active_angle": 0.05,
        "opening_keep": "orientation",
        "opening": FAST,
    },
    "chain joints, qp 0.3 rad, qa 0.02 by tau_ext, orientation kept, fast": {
        "opening_passive_angle": 0.3,
        "opening_active_angle": 0.02,
        "opening_keep": "orientation",
        "opening": FAST,
    },
    "chain joints, qp 0.2 rad, qa 0.02 by tau_ext, position kept, fast": {
        "opening_passive_angle": 0.2,
        "opening_active_angle": 0.02,
        "opening_keep": "position",
        "opening": FAST,
    },
}
COLLISION_VARIANTS = {
    "along F_ext_hat (force) 0.05 m": {
        "retraction_direction": "force",
        "retraction_distance": 0.05,
        "retraction": SLOW_RETRACTION,
    },
    "along F_ext_hat (force) 0.1 m": {
        "retraction_direction": "force",
        "retraction_distance": 0.1,
        "retraction": SLOW_RETRACTION,
    },
    "along F_ext_hat (force) 0.1 m, fast": {
        "retraction_direction": "force",
        "retraction_distance": 0.1,
        "retraction": FAST,
    },
    "along F_ext_hat (force) 0.3 m (the authors')": {
        "retraction_direction": "force",
        "retraction_distance": 0.3,
        "retraction": SLOW_RETRACTION,
    },
    "along J_x,qa tau_ext (joint_torque) 0.1 m": {
        "retraction_direction": "joint_torque",
        "retraction_distance": 0.1,
        "retraction": SLOW_RETRACTION,
    },
    "back along the path 0.05 m": {
        "retraction_direction": "path",
        "retraction_distance": 0.05,
        "retraction": SLOW_RETRACTION,
    },
    "back along the path 0.1 m": {
        "retraction_direction": "path",
        "retraction_distance": 0.1,
        "retraction": SLOW_RETRACTION,
    },
    "back along the path 0.2 m": {
        "retraction_direction": "path",
        "retraction_distance": 0.2,
        "retraction": SLOW_RETRACTION,
    },
    "back along the path 0.1 m, fast": {
        "retraction_direction": "path",
        "retraction_distance": 0.1,
        "retraction": FAST,
    },
}


def _one(run, inputs) -> list[dict]:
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
    variants = CLAMPING_VARIANTS if clamping else COLLISION_VARIANTS
    reaction = (
        reaction_for(Action.STRUCTURE_OPENING, contact.chain)
        if clamping
        else reaction_for(Action.RETRACTION)
    )
    rows = []
    base = loop.stack.config
    for name, overrides in {**variants, "": None}.items():
        if overrides is None:
            r = reaction_for(Action.ZERO_G)
        else:
            r = reaction
            loop.stack.config = replace(base, reactions=replace(base.reactions, **overrides))
        outcome = run_branch(loop, r, cf)
        loop.stack.config = base
        rows.append(
            {
                "event_id": run.event_id,
                "decision": 0,
                # the openings of all chains in one row of the summary
                "reaction": r.name if overrides is None else r.name.rstrip("123").rstrip("_"),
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
    parser.add_argument("--out", default=None, help="write the per-branch table (Parquet)")
    args = parser.parse_args()
    inputs = load_inputs(args.config, quick=args.quick)
    runs = catalogue(inputs.config, inputs.plant, inputs.bench)
    if args.kind:
        runs = [r for r in runs if r.scenario.contact.kind == args.kind]
    rows = Parallel(n_jobs=args.n_jobs)(delayed(_one)(r, inputs) for r in runs)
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
    fixed = ("contact_type", "reaction", "variant", "branches", "median_final_over_decision")
    shares = [c for c in table.columns if c not in (*fixed, "median_impulse", "failed")]
    table[shares] *= 100
    print(table.round(2).to_string(index=False))


if __name__ == "__main__":
    main()
