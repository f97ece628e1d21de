"""Every public function and method documents its parameters and return value (numpydoc)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import numpydoc.validate
import pytest

import prcontact
from prcontact import cli

# PR01 parameter not documented, PR02 unknown parameter documented, RT01 no Returns
# section, GL08 no docstring, SS01 no summary. Extended summaries, See Also and Examples
# are welcome but not required.
REQUIRED = {"GL08", "SS01", "PR01", "PR02", "RT01"}


def public_callables() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(prcontact.__path__, "prcontact."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
                continue
            if inspect.isfunction(obj):
                names.append(f"{module.__name__}.{name}")
            elif inspect.isclass(obj) and not issubclass(obj, Exception):
                names.append(f"{module.__name__}.{name}")
                for attr, member in vars(obj).items():
                    if not attr.startswith("_") and inspect.isfunction(member):
                        names.append(f"{module.__name__}.{name}.{attr}")
    return names


NAMES = public_callables()
CLI_COMMANDS = {
    command.callback
    for typer_app in (cli.app, cli.robot_app, cli.dataset_app, cli.monitor_app, cli.bench_app)
    for command in typer_app.registered_commands
}


def test_the_public_api_is_found():
    assert "prcontact.robot.model.RobotModel.mass_matrix" in NAMES
    assert len(NAMES) > 40


@pytest.mark.parametrize("name", NAMES)
def test_public_callable_is_documented(name):
    errors = [
        (code, text)
        for code, text in numpydoc.validate.validate(name)["errors"]
        if code in REQUIRED
    ]
    # CLI commands are documented by their --help text, and classes by their attributes
    obj = numpydoc.validate.Validator._load_obj(name)
    if inspect.isclass(obj) or obj in CLI_COMMANDS:
        errors = [(c, t) for c, t in errors if c not in {"RT01", "PR01"}]
    assert not errors, f"{name}: {errors}"
