"""Parameter sets: the shipped TOML, the plant's deviations, and errors naming key and file."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from prcontact.errors import ConfigError
from prcontact.robot import (
    BodyParameters,
    ParameterErrors,
    load_robot,
    load_robot_sets,
    perturb,
    symmetric_robot,
)

from conftest import IMES_TOML

TEXT = IMES_TOML.read_text()


def write(tmp_path, text, name="robot.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_file_has_model_and_plant():
    sets = load_robot_sets(IMES_TOML)
    assert list(sets) == ["model", "plant"]
    model = sets["model"]
    assert [round(math.degrees(leg.psi), 4) for leg in model.legs] == [90.0, 210.7631, 330.4901]
    r_b = [math.hypot(*leg.base) for leg in model.legs]
    np.testing.assert_allclose(r_b, [0.6877, 0.6922, 0.6666], atol=1e-7)
    for leg in model.legs:  # B_i = r_b [sin psi, -cos psi]
        r = math.hypot(*leg.base)
        np.testing.assert_allclose(
            leg.base, [r * math.sin(leg.psi), -r * math.cos(leg.psi)], atol=1e-7
        )
    assert model.legs[1].friction_passive.coulomb == 0.0381


def test_plant_deviates_within_the_configured_bounds_and_is_reproducible():
    model, plant = load_robot(IMES_TOML, "model"), load_robot(IMES_TOML, "plant")
    assert plant == load_robot(IMES_TOML, "plant")
    assert plant != model
    for m, p in zip(model.legs, plant.legs, strict=True):
        assert 0 < max(abs(a - b) for a, b in zip(m.base, p.base, strict=True)) <= 0.0003
        assert 0 < abs(m.l1 - p.l1) <= 0.0002
        assert 0 < abs(m.psi - p.psi) <= math.radians(0.02)
        assert 0 < abs(p.active.mass / m.active.mass - 1) <= 0.10
        assert 0 < abs(p.passive.inertia / m.passive.inertia - 1) <= 0.15
        assert max(abs(a - b) for a, b in zip(m.active.com, p.active.com, strict=True)) > 0
        assert abs(p.friction_active.viscous / m.friction_active.viscous - 1) <= 0.30
    assert plant.platform.com != (0.0, 0.0)  # the platform's centre of mass leaves P


def test_zero_errors_reproduce_the_model_and_seeds_differ():
    model = load_robot(IMES_TOML, "model")
    assert perturb(model, ParameterErrors(), seed=3) == model
    errors = ParameterErrors(mass_relative=0.1)
    assert perturb(model, errors, seed=1) != perturb(model, errors, seed=2)


def test_parameters_are_immutable():
    model = load_robot(IMES_TOML, "model")
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.legs[0].l1 = 1.0  # type: ignore[misc]


def test_symmetric_robot_matches_the_nominal_imes_robot():
    robot = symmetric_robot()
    assert robot.legs[0].base == pytest.approx((0.6829, 0.0))
    assert robot.legs[0].active.inertia == pytest.approx(0.06404, abs=1e-5)
    assert robot.legs[0].passive.inertia == pytest.approx(0.02401, abs=1e-5)
    assert robot.platform.inertia == pytest.approx(0.003675, abs=1e-6)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            ("l1 = 0.58152", "l1 = 0.58152\nlength = 1.0"),
            r"unknown key 'model\.legs\[0\]\.length'",
        ),
        (("l1 = 0.58152\n", ""), r"missing key 'model\.legs\[0\]\.l1'"),
        (("l1 = 0.58152", 'l1 = "0.58"'), r"'model\.legs\[0\]\.l1' must be a number, got '0\.58'"),
        (("l1 = 0.58152", "l1 = true"), r"'model\.legs\[0\]\.l1' must be a number"),
        (("mass = 0.642", "mass = -0.642"), r"in \[model\.platform\]: body\.mass .* must be > 0"),
        (
            ("mass = 0.642", "mas = 0.642"),
            r"missing key 'model\.platform\.mass'; is 'model\.platform\.mas' a misspelling",
        ),
        (
            ("com = [0.0, 0.0]", "com = [0.0]"),
            r"'model\.platform\.com' must be a list of 2 finite numbers",
        ),
        (("working_mode = 1", "working_mode = 2"), r"working_mode = 2 must be \+1"),
        (("coulomb = 0.56496", "coulomb = -1.0"), r"friction\.coulomb = -1\.0 must be >= 0"),
        (("viscous = 0.0016518", "visc = 0.0016518"), r"unknown key .*friction\.active\.visc'"),
        (('derive_from = "model"', 'derive_from = "modle"'), r"unknown set 'modle'"),
        (("seed = 20240601", 'seed = "x"'), r"'plant\.seed' must be an integer"),
        (("mass_relative = 0.10", "mass_relative = 1.5"), r"mass_relative must be < 1"),
        (
            ("com_position = 0.01", "com_positon = 0.01"),
            r"unknown key 'plant\.errors\.com_positon'",
        ),
    ],
)
def test_bad_keys_and_values_are_named_with_the_file(tmp_path, edit, message):
    old, new = edit
    assert old in TEXT
    path = write(tmp_path, TEXT.replace(old, new, 1))
    with pytest.raises(ConfigError, match=re.escape(str(path)) + ".*" + message):
        load_robot_sets(path)


def test_wrong_number_of_legs(tmp_path):
    start = TEXT.index("[[model.legs]]              # chain C3")
    end = TEXT.index("# ----", start)
    path = write(tmp_path, TEXT[:start] + TEXT[end:])
    with pytest.raises(ConfigError, match=r"exactly 3 legs, got 2"):
        load_robot(path)


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_robot(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_robot(write(tmp_path, "[model\nmass = 1"))
    with pytest.raises(ConfigError, match="has no parameter set 'real'; it has: model, plant"):
        load_robot(IMES_TOML, "real")
    with pytest.raises(ConfigError, match="must be a parameter-set table"):
        load_robot(write(tmp_path, "mass = 1.0\n"))
    cycle = '[a]\nderive_from = "b"\nseed = 1\n[b]\nderive_from = "a"\nseed = 1\n'
    with pytest.raises(ConfigError, match="in a cycle"):
        load_robot_sets(write(tmp_path, cycle))


def test_body_parameters_validate_in_python():
    with pytest.raises(ConfigError, match="inertia"):
        BodyParameters(mass=1.0, com=(0.0, 0.0), inertia=0.0)
    with pytest.raises(ConfigError, match="2-vector"):
        BodyParameters(mass=1.0, com=(0.0, 0.0, 1.0), inertia=1.0)  # type: ignore[arg-type]
