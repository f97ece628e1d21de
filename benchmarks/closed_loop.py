"""Real-time factor of the closed loop (MuJoCo plant + robot-side stack) on one core.

Run: ``.venv/bin/python benchmarks/closed_loop.py``. Prints, per scenario, the simulated
time over the wall time and the time per 1 kHz tick; splits a tick into plant (MuJoCo and
sensors) and stack (model, observer, control); and times campaign events as a campaign
runs them, counterfactual branches included (the figure that sets a campaign's time; aim
>= 50x real time), beside MuJoCo's own step on the same core at the same moment (this
shared machine's speed varies by up to 1.7x from minute to minute).
"""

from __future__ import annotations

import os
import platform
import time

import mujoco
import numpy as np

from prcontact.control.reactions import Action
from prcontact.control.stack import RobotStack
from prcontact.robot import RobotModel, load_robot
from prcontact.sim.bench import ClosedLoop, react_on_detection, run_scenario
from prcontact.sim.campaign import catalogue
from prcontact.sim.config import BenchConfig
from prcontact.sim.episode import run_event
from prcontact.sim.plant import Plant
from prcontact.sim.runner import load_inputs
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


def campaign_events(n: int = 30) -> None:
    """Events of the default campaign drawn at random (seeded), as its workers run them
    (an even stride would alias with the catalogue's order of cases)."""
    inputs = load_inputs("configs/campaign.toml")
    runs = catalogue(inputs.config, inputs.plant, inputs.bench)
    chosen = [runs[i] for i in np.random.default_rng(0).choice(len(runs), n, replace=False)]
    ticks = 0
    step, run_ticks = ClosedLoop.step, ClosedLoop.run

    def counted_step(loop: ClosedLoop) -> object:
        nonlocal ticks
        ticks += 1
        return step(loop)

    def counted_run(loop: ClosedLoop, n: int, *args: object, **kwargs: object) -> int:
        nonlocal ticks
        done = run_ticks(loop, n, *args, **kwargs)
        ticks += done
        return done

    # one event first, untimed: a campaign worker's first event loads what the others reuse
    run_event(chosen[0], inputs.model, inputs.plant, inputs.bench, inputs.config)
    ClosedLoop.step, ClosedLoop.run = counted_step, counted_run
    try:
        t0 = time.perf_counter()
        for run in chosen:
            run_event(run, inputs.model, inputs.plant, inputs.bench, inputs.config)
        wall = time.perf_counter() - t0
    finally:
        ClosedLoop.step, ClosedLoop.run = step, run_ticks
    simulated = ticks * inputs.bench.stack.dt
    print(
        f"  campaign events ({len(chosen)} runs, branches included): "
        f"{simulated / wall:5.1f}x real time ({wall / ticks * 1e6:5.1f} us per tick, "
        f"{wall / len(chosen):.2f} s per event)"
    )


def mujoco_step_time(plant_params, bench: BenchConfig) -> float:
    """Seconds per ``mj_step`` of the plant (no body part) at rest, best of 5."""
    p = Plant(plant_params, bench)
    p.reset(np.zeros(3))
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(2000):
            mujoco.mj_step(p.model, p.data)
        best = min(best, (time.perf_counter() - t0) / 2000)
    return best


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(
            0, {int(os.environ.get("BENCH_CPU", min(os.sched_getaffinity(0))))}
        )  # one core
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
    print(f"  MuJoCo's mj_step alone: {mujoco_step_time(plant, bench) * 1e6:5.1f} us")
    campaign_events()
    print(f"  MuJoCo's mj_step alone: {mujoco_step_time(plant, bench) * 1e6:5.1f} us")


if __name__ == "__main__":
    main()
