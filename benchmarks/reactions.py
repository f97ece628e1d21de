"""Relief of each reaction variant, started at detection, on the campaign's contacts.

Run: ``.venv/bin/python benchmarks/reactions.py [--quick] [--n-jobs 2]``. Each run of the
default campaign is simulated up to the stack's detection; there the closed loop is forked
once per variant (a reaction of the true contact's class, with settings overridden), and
each branch runs for the campaign's counterfactual duration. It prints, per true contact
type and variant: how often the contact was freed within 0.3 s and by the end of the
branch, the final force as a share of zero-g's, the share of branches that raised the
force beyond zero-g's branch (harm, by the campaign's margin) or beyond the decision-instant
force, and how many branches the plant's watchdogs stopped. This is how the defaults of
``[stack.reactions]`` were chosen (see the issue notes); the campaign's counterfactuals give
the same figures for the defaults in the report.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import pandas as pd
from joblib import Parallel, delayed

from prcontact.control.config import MotionLimits
from prcontact.control.reactions import Action, reaction_for
from prcontact.sim.bench import ClosedLoop
from prcontact.sim.campaign import catalogue
from prcontact.sim.episode import run_branch
from prcontact.sim.plant import PlantError
from prcontact.sim.runner import load_inputs

FAST = MotionLimits((0.5, 0.5, 3.0), (10.0, 10.0, 40.0), (500.0, 500.0, 2000.0))
SLOW_OPENING = MotionLimits((0.3, 0.3, 1.5), (5.0, 5.0, 20.0), (200.0, 200.0, 800.0))
SLOW_RETRACTION = MotionLimits((0.3, 0.3, 1.0), (5.0, 5.0, 10.0), (200.0, 200.0, 400.0))
CAMPAIGN = Path(__file__).resolve().parents[1] / "configs" / "campaign.toml"
# name -> overrides of [stack.reactions]; "zero_g" and "none" are the references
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
    "retraction 0.05 m along F_ext_hat, slow": {
        "retraction_distance": 0.05,
        "retraction": SLOW_RETRACTION,
    },
    "retraction 0.1 m along F_ext_hat, slow": {
        "retraction_distance": 0.1,
        "retraction": SLOW_RETRACTION,
    },
    "retraction 0.1 m along F_ext_hat, fast": {"retraction_distance": 0.1, "retraction": FAST},
    "retraction 0.3 m along F_ext_hat, slow": {
        "retraction_distance": 0.3,
        "retraction": SLOW_RETRACTION,
    },
    "retraction 0.1 m, joint-torque direction, slow": {
        "retraction_distance": 0.1,
        "retraction_direction": "joint_torque",
        "retraction": SLOW_RETRACTION,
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
    for name, overrides in {**variants, "zero-g": None}.items():
        if overrides is None:
            r = reaction_for(Action.ZERO_G)
        else:
            r = reaction
            loop.stack.config = replace(base, reactions=replace(base.reactions, **overrides))
        outcome = run_branch(loop, r, cf)
        loop.stack.config = base
        rows.append(
            {
                "event": run.event_id,
                "kind": contact.kind,
                "target": contact.target,
                "variant": name,
                "force_at_decision": outcome.force_at_decision,
                "peak": outcome.peak,
                "final": outcome.final,
                "release": outcome.release,
                "fraction": outcome.fraction,
                "failed": bool(outcome.failure),
            }
        )
    return rows


def summary(frame: pd.DataFrame, margin: float) -> pd.DataFrame:
    zero_g = frame[frame["variant"] == "zero-g"].set_index("event")
    out = []
    for (kind, variant), g in frame.groupby(["kind", "variant"], sort=False):
        g = g.set_index("event")
        fb = zero_g.loc[g.index]
        ok = ~g["failed"]
        release = g["release"].where(ok)
        out.append(
            {
                "contact": kind,
                "variant": variant,
                "n": len(g),
                "freed 0.3 s %": 100 * float((release <= 0.3).mean()),
                "freed by end %": 100 * float(release.notna().mean()),
                "final < zero-g %": 100 * float((g["final"] < fb["final"]).mean()),
                "final < zero-g or both freed %": 100
                * float(
                    (
                        (g["final"] < fb["final"]) | (g["release"].notna() & fb["release"].notna())
                    ).mean()
                ),
                "final / decision (median)": float(
                    (g["final"] / g["force_at_decision"].clip(lower=1e-9)).median()
                ),
                "harm vs zero-g %": 100 * float(((g["peak"] > fb["peak"] + margin) | ~ok).mean()),
                "rise vs decision %": 100
                * float(((g["peak"] > g["force_at_decision"] + margin) | ~ok).mean()),
                "shortened %": 100 * float((g["fraction"] < 1.0).mean()),
                "watchdog stops": int((~ok).sum()),
            }
        )
    return pd.DataFrame(out)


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
    pd.set_option("display.width", 200)
    pd.set_option("display.max_columns", 20)
    table = summary(frame, inputs.config.counterfactuals.margin)
    print(
        f"{len(runs)} runs, {frame['event'].nunique()} detected contacts; branches of "
        f"{inputs.config.counterfactuals.duration:g} s from detection"
    )
    print(table.round(2).to_string(index=False))


if __name__ == "__main__":
    main()
