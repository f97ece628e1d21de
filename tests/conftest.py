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
