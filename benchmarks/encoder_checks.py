"""Which encoder slips the monitor's two consistency checks see, over the workspace.

Run: ``.venv/bin/python benchmarks/encoder_checks.py [--poses 4000]``. Poses are drawn
uniformly in x, y in [-0.15, 0.15] m and phi in [-30, 30] deg, kept where a reaction may
go (``prcontact.control.reactions.feasible``). At each, one active encoder reads its angle
plus a slip; the monitor checks (``configs/monitor.toml`` ``[checks]``):

1. the passive encoders against the forward kinematics of the active ones
   (``encoder_tolerance_deg``): the forward kinematics moves the pose to fit the slipped
   angle, and at some poses the passive angles then stay within the tolerance;
2. each leg's coupling point placed by its own two encoders against the rigid platform
   triangle (``coupling_tolerance``), which needs no forward kinematics.

It prints, per leg and slip, the share of poses check 1 misses and the smallest misfit of
check 2; the misfit without a slip (the plant's true angles, quantised like the encoders,
judged with the model's lengths: model error and resolution); and the smallest slip check
2 sees at every pose.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from prcontact.control.config import ReactionConfig
from prcontact.control.reactions import feasible
from prcontact.monitor.config import CheckConfig
from prcontact.monitor.kernels import coupling_geometry, coupling_misfit
from prcontact.robot import RobotModel
from prcontact.robot.config import load_robot_sets
from prcontact.robot.realtime import ModelStatus, RealtimeModel
from prcontact.sim.config import load_bench

ROOT = Path(__file__).resolve().parents[1]
SLIPS_DEG = (0.5, 1.0, 2.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=4000)
    args = parser.parse_args()
    sets = load_robot_sets(ROOT / "configs" / "imes_3rrr.toml")
    bench = load_bench(ROOT / "configs" / "bench.toml")
    checks = CheckConfig()
    model, plant = RobotModel(sets["model"]), RobotModel(sets["plant"])
    realtime = RealtimeModel(sets["model"])
    legs, sides = coupling_geometry(sets["model"])
    rng = np.random.default_rng(0)
    n = args.poses
    x = np.column_stack(
        [
            rng.uniform(-0.15, 0.15, n),
            rng.uniform(-0.15, 0.15, n),
            np.radians(rng.uniform(-30.0, 30.0, n)),
        ]
    )
    x = x[feasible(model, x, ReactionConfig())]
    angles = model.inverse_kinematics(x)
    print(
        f"{len(x)} poses; tolerances: passive {checks.encoder_tolerance_deg} deg, coupling "
        f"{checks.coupling_tolerance * 1e3:.1f} mm"
    )
    per_degree = np.inf
    for slip_deg in SLIPS_DEG:
        for leg in range(3):
            missed, misfit = 0, np.inf
            for qa0, qp in zip(angles.qa, angles.qp, strict=True):
                qa = qa0.copy()
                qa[leg] += math.radians(slip_deg)
                status = realtime.update(qa, np.zeros(3), qp)
                off = math.degrees(realtime.passive_mismatch(qp))
                missed += status == ModelStatus.OK and off <= checks.encoder_tolerance_deg
                misfit = min(misfit, coupling_misfit(legs, sides, qa, qp))
            per_degree = min(per_degree, misfit / slip_deg)
            print(
                f"slip {slip_deg:3.1f} deg, motor {leg + 1}: the passive check misses "
                f"{missed / len(x):6.1%} of the poses; smallest coupling misfit "
                f"{misfit * 1e3:6.2f} mm"
            )
    # no slip: the plant's angles as the encoders read them, the model's lengths
    active = 2 * math.pi / 2**bench.encoders.active_bits
    passive = 2 * math.pi / 2**bench.encoders.passive_bits
    true = plant.inverse_kinematics(x)
    qa_read = np.round(true.qa / active) * active
    qp_read = np.round(true.qp / passive) * passive
    nominal = np.array(
        [coupling_misfit(legs, sides, a, p) for a, p in zip(qa_read, qp_read, strict=True)]
    )
    print(
        f"no slip (model error, encoder resolution): coupling misfit max "
        f"{nominal.max() * 1e3:.3f} mm, p99 {np.percentile(nominal, 99) * 1e3:.3f} mm"
    )
    print(
        f"the coupling check sees every slip of at least "
        f"{checks.coupling_tolerance / per_degree:.2f} deg at every pose drawn"
    )


if __name__ == "__main__":
    main()
