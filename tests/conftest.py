"""Shared fixtures: the IMES robot of docs/sources.md, a strongly asymmetric robot, and one quick
reproduction of the whole pipeline for the tests that read its results."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from prcontact.monitor.config import DecisionConfig, MonitorConfig
from prcontact.robot import (
    BodyParameters,
    JointFriction,
    ParameterErrors,
    RobotModel,
    RobotParameters,
    load_robot,
    perturb,
)

ROOT = Path(__file__).resolve().parents[1]
IMES_TOML = ROOT / "configs" / "imes_3rrr.toml"

settings.register_profile(
    "default", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("default")


def asymmetric_robot() -> RobotParameters:
    """IMES robot with large, deliberate asymmetries: every leg differs, centres of mass
    lie off the link axes, the platform's lies off P, all joints have friction."""
    base = load_robot(IMES_TOML, "model")
    errors = ParameterErrors(
        base_position=0.02,
        psi=math.radians(3.0),
        link_length=0.02,
        coupling_position=0.01,
        mass_relative=0.3,
        com_position=0.03,
        inertia_relative=0.3,
        viscous_relative=0.5,
        coulomb_relative=0.5,
    )
    robot = perturb(base, errors, seed=7)
    legs = tuple(
        replace(
            leg,
            passive=replace(leg.passive, com=(leg.passive.com[0], 0.02 * (-1) ** i)),
            friction_passive=JointFriction(0.05 + 0.01 * i, 0.03),
            friction_coupling=JointFriction(0.01, 0.02 + 0.01 * i),
        )
        for i, leg in enumerate(robot.legs)
    )
    return replace(robot, legs=legs, platform=BodyParameters(0.9, (0.02, -0.015), 0.005))


ROBOTS = {
    "imes": lambda: load_robot(IMES_TOML, "model"),
    "asymmetric": asymmetric_robot,
}


@pytest.fixture(params=sorted(ROBOTS), scope="module")
def model(request) -> RobotModel:
    """The batched model of each test robot."""
    return RobotModel(ROBOTS[request.param]())


@pytest.fixture(scope="module")
def imes() -> RobotModel:
    """The batched model of the IMES robot (model parameter set)."""
    return RobotModel(load_robot(IMES_TOML, "model"))


# Poses of the experiments' workspace (docs/sources.md): |[x, y]| <= 0.3 m, |phi| <= 25 deg.
poses = st.tuples(st.floats(0.0, 0.3), st.floats(-math.pi, math.pi), st.floats(-25.0, 25.0)).map(
    lambda t: np.array([t[0] * math.cos(t[1]), t[0] * math.sin(t[1]), math.radians(t[2])])
)
twists = st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-1.5, 1.5)).map(np.array)


def tiny_campaign(tmp_path, name="tiny.toml", cases='["platform", "leg2_passive"]'):
    """A campaign of three runs with short counterfactual branches, for the tests."""
    path = tmp_path / name
    bench = ROOT / "configs" / "bench.toml"
    path.write_text(f"""
name = "tiny"
seed = 7
repetitions = 1
robot = "{IMES_TOML}"
bench = "{bench}"
collisions = {cases}
clampings = ["leg1"]
[[configurations]]
name = "centre"
xy = [0.0, 0.0]
[ranges]
speed = [0.3, 0.4]
[recording]
window = 0.15
[counterfactuals]
step = 0.01
horizon = 0.01
duration = 0.05
""")
    return path


QUICK = "quick_results"


def _group(item) -> str:
    marks = [
        m.args[0] if m.args else m.kwargs.get("name", "default")
        for m in item.iter_markers("xdist_group")
    ]
    if marks:
        return "_".join(marks)  # as pytest-xdist joins them
    return QUICK if QUICK in item.fixturenames else item.nodeid.partition("::")[0]


def pytest_collection_modifyitems(items):
    """Under ``pytest -n N --dist loadgroup --no-loadscope-reorder`` (make test): the tests
    that read the quick reproduction (its fixture, or the group named after it) run in one
    process, so it is made once, and first, being the longest; every other file's tests run
    in one process, so its module fixtures are built once."""
    for item in items:
        if next(item.iter_markers("xdist_group"), None) is None:
            item.add_marker(pytest.mark.xdist_group(_group(item)))
    items.sort(key=lambda item: _group(item) != QUICK)


@pytest.fixture(scope="session")
def quick_results(tmp_path_factory):
    """``prcontact reproduce --quick --analyses`` once per session, from a directory
    without ``configs/`` (the defaults ship with the package): its output directory."""
    from prcontact.cli import main

    out = tmp_path_factory.mktemp("quick")
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(out)
        assert main(["reproduce", "--quick", "--analyses", "--out", str(out)]) == 0
    return out


# --- the contact monitor with small networks (test_monitor, test_live) ------------------


@pytest.fixture(scope="session")
def sets():
    """The IMES robot's parameter sets (``model``, ``plant``)."""
    from prcontact.robot.config import load_robot_sets

    return load_robot_sets(IMES_TOML)


@pytest.fixture(scope="session")
def models(tmp_path_factory, sets):
    """Small contact-type (time course and paper) and chain networks on synthetic data."""
    import pandas as pd

    from prcontact.learn.classifiers import chain_classifier, contact_type_classifier
    from prcontact.learn.model_file import save_model
    from prcontact.monitor.networks import F_EXT_HAT, Q_P

    rng = np.random.default_rng(0)
    n = 3000
    clamping = rng.uniform(size=n) < 0.5
    frame = pd.DataFrame(
        {
            "F_ext_hat_x": rng.normal(0, 15, n),
            "F_ext_hat_y": rng.normal(0, 15, n),
            "F_ext_hat_phi": np.where(clamping, 1.5, -0.3) + rng.normal(0, 0.5, n),
            "x_hat_x": rng.uniform(-0.05, 0.05, n),
            "x_hat_y": rng.uniform(-0.05, 0.05, n),
            "x_hat_phi": rng.uniform(-0.2, 0.2, n),
            **{f"d{c}_dt": rng.normal(0, 50, n) for c in F_EXT_HAT},
            **{f"d{c}_dt": rng.normal(0, 0.1, n) for c in Q_P},
            "contact_type": np.where(clamping, "clamping", "collision"),
            "chain": np.where(clamping, rng.integers(0, 3, n), -1),
        }
    )
    # the joint angles of the poses, for the pose features
    joints = RobotModel(sets["model"]).inverse_kinematics(
        frame[["x_hat_x", "x_hat_y", "x_hat_phi"]].to_numpy()
    )
    for i in range(3):
        frame[f"qa_{i + 1}"], frame[f"qp_{i + 1}"] = joints.qa[:, i], joints.qp[:, i]
    y = clamping.astype(int)
    out = tmp_path_factory.mktemp("models")
    for name, time_course in (("contact_type_time_course", True), ("contact_type", False)):
        pipe = contact_type_classifier(
            (8,), max_iter=80, time_course=time_course, robot=sets["model"]
        ).fit(frame, y)
        save_model(out / f"{name}.json", pipe, "contact_type", {"test": True})
    for m in range(1, 6):  # the ensemble the monitor uses by default
        pipe = contact_type_classifier(
            (8,), random_state=m, max_iter=80, time_course=True, robot=sets["model"]
        )
        save_model(
            out / f"contact_type_time_course_member_{m}.json",
            pipe.fit(frame, y),
            "contact_type",
            {"member": m},
        )
    clamped = frame[clamping]
    chain = chain_classifier(sets["model"], (8,), max_iter=80).fit(clamped, clamped["chain"])
    save_model(out / "chain.json", chain, "chain", {"test": True})
    return out


def monitor_for(sets, models, config=None, stack=None, bench=None):
    """A contact monitor with the small networks, on ``stack`` or a fresh one."""
    from prcontact.monitor.monitor import ContactMonitor
    from prcontact.sim.config import BenchConfig

    bench = bench or BenchConfig()
    return ContactMonitor.from_files(
        sets["model"], bench.stack if stack is None else stack.config, models, config, stack
    )


# the test networks are not confident: react on the first detected tick, either way
EAGER = MonitorConfig(decision=DecisionConfig(t_low=0.5, t_high=0.5))
