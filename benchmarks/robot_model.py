"""Timing of the robot model: single-pose (1 kHz) path and batched path.

Run: ``.venv/bin/python benchmarks/robot_model.py [--config FILE] [--n N]``. Prints the
median time per call over repeated runs (single pose) and poses per second (batched).
Aims: all terms of one tick <= 30 us; ``M_x`` batched >= 1e6 poses/s.
"""

from __future__ import annotations

import argparse
import platform
import time
import timeit
from collections.abc import Callable

import numpy as np

from prcontact.robot import RobotModel, load_robot


def per_call(fn: Callable[[], object], number: int, repeat: int = 7) -> float:
    """Median seconds per call over ``repeat`` runs of ``number`` calls."""
    return float(np.median(timeit.repeat(fn, number=number, repeat=repeat)) / number)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/imes_3rrr.toml")
    parser.add_argument("--n", type=int, default=100_000, help="poses in the batched runs")
    args = parser.parse_args()

    model = RobotModel(load_robot(args.config, "model"))
    t0 = time.perf_counter()
    rt = model.realtime()
    x = np.array([0.05, -0.03, 0.2])
    xd = np.array([0.3, -0.2, 0.5])
    rt.update_pose(x, xd)  # first call compiles (or loads the on-disk cache)
    warm = time.perf_counter() - t0
    angles = model.inverse_kinematics(x)
    qa, qp = angles.qa.copy(), angles.qp.copy()
    qad = model.jacobian_qa_x(x) @ xd
    xdd = np.array([1.0, -0.5, 2.0])
    F = np.empty(3)

    print(
        f"machine: {platform.machine()}, {platform.python_implementation()} "
        f"{platform.python_version()}, numpy {np.__version__}"
    )
    print(f"realtime model ready after {warm * 1e3:.0f} ms (compile or cache load)\n")
    print("single pose, compiled path (median per call):")
    n = 20_000
    tau = np.empty(3)
    rows = [
        ("IK", lambda: rt.inverse_kinematics(x)),
        ("FK from passive encoders", lambda: rt.forward_kinematics(qa, qp)),
        ("IK + Jacobians (G, J_qa,x, J_x,qa, singularity)", lambda: rt.update_jacobians(x)),
        ("IK + Jacobians + J-dots + M_x + C_x + c_x + F_fr,x", lambda: rt.update_pose(x, xd)),
        (
            "tick: FK + Jacobians + J-dots + M_x + C_x + c_x + F_fr,x",
            lambda: rt.update(qa, qad, qp),
        ),
        ("inverse dynamics F_m (from the tick's terms)", lambda: rt.inverse_dynamics(xdd, F)),
        ("tau_a = J_x,qa^T F_m", lambda: rt.actuator_torques(F, tau)),
        ("forward dynamics x'' (from the tick's terms)", lambda: rt.forward_dynamics(tau, F, F)),
    ]
    times = {}
    for name, fn in rows:
        times[name] = per_call(fn, n)
        print(f"  {name:62s} {times[name] * 1e6:8.2f} us")
    names = list(times)
    print(
        f"  {'  of which Jacobians alone (row 3 - row 1)':62s} "
        f"{(times[names[2]] - times[names[0]]) * 1e6:8.2f} us"
    )
    print(
        f"  {'  of which J-dots + M_x + C_x + c_x + F_fr,x (row 4 - row 3)':62s} "
        f"{(times[names[3]] - times[names[2]]) * 1e6:8.2f} us"
    )

    print("\nsingle pose through the batched numpy path, for comparison:")
    rows = [
        ("IK", lambda: model.inverse_kinematics(x)),
        ("J_x,qa", lambda: model.jacobian_x_qa(x)),
        ("M_x", lambda: model.mass_matrix(x)),
        ("inverse dynamics", lambda: model.inverse_dynamics(x, xd, xdd)),
    ]
    for name, fn in rows:
        print(f"  {name:62s} {per_call(fn, 500) * 1e6:8.2f} us")

    rng = np.random.default_rng(0)
    N = args.n
    r = 0.3 * np.sqrt(rng.uniform(size=N))
    t = rng.uniform(0, 2 * np.pi, N)
    X = np.column_stack([r * np.cos(t), r * np.sin(t), np.deg2rad(rng.uniform(-25, 25, N))])
    XD = rng.uniform(-0.3, 0.3, (N, 3))
    XDD = rng.uniform(-1, 1, (N, 3))
    print(f"\nbatched numpy path, N = {N} poses (poses per second):")
    rows = [
        ("IK", lambda: model.inverse_kinematics(X)),
        ("J_x,qa", lambda: model.jacobian_x_qa(X)),
        ("M_x", lambda: model.mass_matrix(X)),
        ("c_x", lambda: model.velocity_terms(X, XD)),
        ("inverse dynamics F_m", lambda: model.inverse_dynamics(X, XD, XDD)),
    ]
    for name, fn in rows:
        print(f"  {name:62s} {N / per_call(fn, 1, repeat=5):12.3g} /s")


if __name__ == "__main__":
    main()
