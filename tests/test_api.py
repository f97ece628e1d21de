"""The top-level namespace: what a user calls, found where it is defined, loaded lazily."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import prcontact

OFFLINE = ("pandas", "sklearn", "mujoco", "matplotlib")


@pytest.mark.parametrize("name", [n for n in prcontact.__all__ if n != "__version__"])
def test_every_public_name_is_its_module_object(name):
    module = importlib.import_module(prcontact._PUBLIC[name])
    assert getattr(prcontact, name) is getattr(module, name)
    assert name in dir(prcontact)


def test_an_unknown_name_says_so():
    with pytest.raises(AttributeError, match="has no attribute 'load_robots'"):
        prcontact.load_robots  # noqa: B018


def _loaded(code: str) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", f"import sys; {code}; print(' '.join(sorted(sys.modules)))"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    return [m for m in OFFLINE if m in out]


def test_the_namespace_keeps_the_robot_side_light():
    # importing the package, and the monitor through it, loads no offline library: a robot
    # PC runs the monitor with the robot side alone
    assert _loaded("import prcontact") == []
    assert _loaded("import prcontact; prcontact.ContactMonitor; prcontact.Measurement") == []
    assert "pandas" in _loaded("import prcontact; prcontact.load_dataset")
