"""Real-time factor of the closed loop (MuJoCo plant + robot-side stack) on one core.

Run: ``.venv/bin/python benchmarks/closed_loop.py``. Prints, per scenario, the simulated
time over the wall time (aim >= 20x real time) and the time per 1 kHz tick, and splits a
tick into plant (MuJoCo and sensors) and stack (model, observer, control).
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from prcontact.control.reactions import Action
from prcontact.control.stack import RobotStack
from prcontact.robot import RobotModel, load_robot
from prcontact.sim.bench import react_on_detection, run_scenario
from prcontact.sim.config import BenchConfig
from prcontact.sim.plant import Plant
from prcontact.sim.scenario import ContactSpec, Scenario, closing_direction


def scenarios(plant_model: RobotModel) -> list[tuple[Scenario, object]]:
    x0 = np.array([0.052, 0.138, 0.435])
    clamp_goal = x0 + 0.12 * closing_direction(plant_model, x0, 0)
    return [
        (
            Scenario("contact-free", (-0.2, -0.1, 0.0), (0.2, 0.1, 0.15), speed=0.3, duration=3.0),
            None,
        ),
        (
            Scenario(
                "collision",
                (0.0, 0.0, 0.0),
                (-0.3, 0.0, 0.0),
                speed=0.4,
                duration=3.0,
                contact=ContactSpec("collision", "lower_arm", "platform", t_contact=0.4),
            ),
            None,
        ),
        (
            Scenario(
                "collision + retraction",
                (0.0, 0.0, 0.0),
                (-0.3, 0.0, 0.0),
                speed=0.4,
                duration=3.0,
                contact=ContactSpec("collision", "lower_arm", "platform", t_contact=0.4),
            ),
            react_on_detection(Action.RETRACTION),
        ),
        (
            Scenario(
                "clamping",
                tuple(x0),
                tuple(clamp_goal),
                speed=0.1,
                duration=3.0,
                contact=ContactSpec("clamping", "hand", "leg1", t_contact=0.4),
            ),
            None,
        ),
    ]


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    model = load_robot("configs/imes_3rrr.toml", "model")
    plant = load_robot("configs/imes_3rrr.toml", "plant")
    bench = BenchConfig()
    print(f"machine: {platform.machine()}, CPython {platform.python_version()}, one core")
    cases = scenarios(RobotModel(plant))
    run_scenario(cases[0][0], model, plant, bench)  # compile / load the kernels once
    for scenario, policy in cases:
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            run_scenario(scenario, model, plant, bench, policy)
            best = min(best, time.perf_counter() - t0)
        ticks = round(scenario.duration / bench.stack.dt)
        print(
            f"  {scenario.name:24s} {scenario.duration / best:6.1f}x real time "
            f"({best / ticks * 1e6:5.1f} us per tick, setup and logging included)"
        )

    # one tick split into its parts (contact-free, after the motion has started)
    p = Plant(plant, bench)
    stack = RobotStack(model, bench.stack)
    p.reset(np.zeros(3))
    stack.move_to(np.array([0.2, 0.1, 0.1]))
    n = 3000
    t_plant = t_stack = 0.0
    for _ in range(n):
        t0 = time.perf_counter()
        m = p.measure()
        t1 = time.perf_counter()
        out = stack.step(m)
        t2 = time.perf_counter()
        p.apply(out.tau_a)
        t3 = time.perf_counter()
        t_plant += (t1 - t0) + (t3 - t2)
        t_stack += t2 - t1
    print(
        f"  per tick: plant (MuJoCo, drives, sensors, truth) {t_plant / n * 1e6:5.1f} us, "
        f"stack (FK, model, observer, trajectory, control) {t_stack / n * 1e6:5.1f} us"
    )


if __name__ == "__main__":
    main()
