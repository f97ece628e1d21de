"""The public namespaces: the top level and each package's ``__all__``, each name found
where it is defined and loaded lazily; the docs name what exists."""

from __future__ import annotations

import importlib
import pkgutil
import re
import subprocess
import sys

import pytest

import prcontact

from conftest import ROOT

OFFLINE = ("pandas", "sklearn", "mujoco", "matplotlib")
PACKAGES = [
    "prcontact",
    *(i.name for i in pkgutil.walk_packages(prcontact.__path__, "prcontact.") if i.ispkg),
]
ROBOT_SIDE = ("prcontact.robot", "prcontact.control", "prcontact.monitor")


def _modules(package: str) -> set[str]:
    return {i.name for i in pkgutil.iter_modules(importlib.import_module(package).__path__)}


def test_every_package_states_its_public_names():
    assert {"prcontact.control", "prcontact.sim", "prcontact.pipeline"} <= set(PACKAGES)
    for package in PACKAGES:
        assert importlib.import_module(package).__all__, package


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_resolves_and_is_no_module(package):
    module = importlib.import_module(package)
    names = [n for n in module.__all__ if n != "__version__"]
    assert len(names) == len(set(names))
    for name in names:
        getattr(module, name)
        assert name in dir(module)
    # a package's public name that is also one of its modules would be the module or the
    # function depending on what was imported first
    assert not set(names) & _modules(package)


@pytest.mark.parametrize(
    "package", [p for p in PACKAGES if hasattr(importlib.import_module(p), "_PUBLIC")]
)
def test_a_lazy_name_is_its_defining_modules_object(package):
    namespace = importlib.import_module(package)
    for name, where in namespace._PUBLIC.items():
        assert getattr(namespace, name) is getattr(importlib.import_module(where), name)


def test_the_top_level_is_a_choice_of_the_packages_names():
    for name, where in prcontact._PUBLIC.items():
        package = ".".join(where.split(".")[:2])
        if package == where or name in _modules(package):
            continue  # prcontact.errors; compare, reproduce, replay (named like their module)
        assert name in importlib.import_module(package).__all__, (name, package)


def test_an_unknown_name_says_so():
    with pytest.raises(AttributeError, match="'prcontact' has no attribute 'load_robots'"):
        prcontact.load_robots  # noqa: B018
    with pytest.raises(AttributeError, match=r"'prcontact\.sim' has no attribute 'load_bnech'"):
        prcontact.sim.load_bnech  # noqa: B018


def test_a_module_is_still_imported_from_its_package():
    from prcontact.pipeline import compare

    assert compare.compare is prcontact.compare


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


def test_the_robot_sides_packages_and_all_their_names_load_no_offline_library():
    imports = "; ".join(f"import {p}" for p in ROBOT_SIDE)
    assert _loaded(imports) == []
    every_name = "; ".join(f"[getattr({p}, n) for n in {p}.__all__]" for p in ROBOT_SIDE)
    assert _loaded(f"{imports}; {every_name}") == []
    assert "mujoco" in _loaded("import prcontact.sim; prcontact.sim.Plant")


DOCS = [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "docs").glob("tutorials/*")]


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


def test_the_docs_name_what_exists():
    named = {
        (path.relative_to(ROOT).as_posix(), dotted)
        for path in DOCS
        for dotted in re.findall(r"\bprcontact(?:\.[A-Za-z_]\w*)+", path.read_text())
    }
    assert len(named) > 20
    assert [n for n in sorted(named) if not _resolves(n[1])] == []
