"""Load robot parameter sets from TOML, with errors that name the key and the file.

A robot file holds named parameter sets (``[model]``, ``[plant]``, ...). A set is either
written out in full or derived from another set with bounded random errors::

    [model]
    coulomb_deadband = 0.01
    [model.platform]
    mass = 0.642
    com = [0.0, 0.0]
    inertia = 0.003675
    [[model.legs]]                 # three times
    base = [0.6877, 0.0]
    psi_deg = 90.0
    l1 = 0.58152
    l2 = 0.62002
    coupling = [0.107, 0.0]
    working_mode = 1               # optional, default +1
    active = { mass = 2.272, com = [0.29, 0.0], inertia = 0.06404 }
    passive = { mass = 0.75, com = [0.311, 0.0], inertia = 0.02401 }
    friction.active = { viscous = 0.0016518, coulomb = 0.56496 }    # friction optional
    friction.passive = { viscous = 0.0983, coulomb = 0.0 }
    friction.coupling = { viscous = 0.0, coulomb = 0.0 }

    [plant]
    derive_from = "model"
    seed = 1
    [plant.errors]                 # every bound optional, default 0
    base_position = 0.0003         # see ParameterErrors
"""

from __future__ import annotations

import difflib
import math
import tomllib
from pathlib import Path
from typing import Any

from prcontact.errors import ConfigError
from prcontact.robot.parameters import (
    BodyParameters,
    JointFriction,
    LegParameters,
    RobotParameters,
)
from prcontact.robot.perturbation import ParameterErrors, perturb


class _Table:
    """A TOML table being read: every key must be used once, with the right type."""

    def __init__(self, data: dict[str, Any], path: str, file: str) -> None:
        self.data = data
        self.path = path
        self.file = file
        self.used: set[str] = set()

    def error(self, message: str) -> ConfigError:
        return ConfigError(f"{self.file}: {message}")

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def _get(self, key: str, required: bool) -> Any:
        self.used.add(key)
        if key not in self.data:
            if required:
                typo = difflib.get_close_matches(key, [k for k in self.data if k not in self.used])
                hint = f"; is '{self.where(typo[0])}' a misspelling of it?" if typo else "; add it"
                raise self.error(f"missing key '{self.where(key)}'{hint}")
            return None
        return self.data[key]

    def number(self, key: str, default: float | None = None) -> float:
        value = self._get(key, default is None)
        if value is None:
            return float(default)  # type: ignore[arg-type]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(
                f"'{self.where(key)}' must be a number, got {value!r} ({type(value).__name__})"
            )
        if not math.isfinite(value):
            raise self.error(f"'{self.where(key)}' must be finite, got {value!r}")
        return float(value)

    def integer(self, key: str, default: int | None = None) -> int:
        value = self._get(key, default is None)
        if value is None:
            return int(default)  # type: ignore[arg-type]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(
                f"'{self.where(key)}' must be an integer, got {value!r} ({type(value).__name__})"
            )
        return value

    def string(self, key: str) -> str:
        value = self._get(key, True)
        if not isinstance(value, str):
            raise self.error(
                f"'{self.where(key)}' must be a string, got {value!r} ({type(value).__name__})"
            )
        return value

    def vector2(self, key: str) -> tuple[float, float]:
        value = self._get(key, True)
        ok = isinstance(value, list) and len(value) == 2
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        if not ok or not all(math.isfinite(v) for v in value):
            raise self.error(
                f"'{self.where(key)}' must be a 2-vector of finite numbers [x, y], got {value!r}"
            )
        return (float(value[0]), float(value[1]))

    def table(self, key: str, required: bool = True) -> _Table | None:
        value = self._get(key, required)
        if value is None:
            return None
        if not isinstance(value, dict):
            raise self.error(f"'{self.where(key)}' must be a table, got {value!r}")
        return _Table(value, self.where(key), self.file)

    def tables(self, key: str) -> list[_Table]:
        value = self._get(key, True)
        if not (isinstance(value, list) and all(isinstance(v, dict) for v in value)):
            raise self.error(f"'{self.where(key)}' must be an array of tables ([[{key}]])")
        return [_Table(v, f"{self.where(key)}[{i}]", self.file) for i, v in enumerate(value)]

    def build(self, cls: type, **kwargs: Any) -> Any:
        """Construct a parameter dataclass, naming this table if a value is invalid."""
        try:
            return cls(**kwargs)
        except ConfigError as e:
            raise self.error(f"in [{self.path}]: {e}") from None

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            where = f"in [{self.path}]" if self.path else "at the top level"
            raise self.error(
                f"unknown key '{self.where(unknown[0])}' {where}; expected one of: "
                f"{', '.join(sorted(self.used))}"
            )


def _body(t: _Table) -> BodyParameters:
    body = t.build(
        BodyParameters, mass=t.number("mass"), com=t.vector2("com"), inertia=t.number("inertia")
    )
    t.finish()
    return body


def _friction(t: _Table | None) -> JointFriction:
    if t is None:
        return JointFriction()
    f = t.build(JointFriction, viscous=t.number("viscous", 0.0), coulomb=t.number("coulomb", 0.0))
    t.finish()
    return f


def _leg(t: _Table) -> LegParameters:
    friction = t.table("friction", required=False)
    if friction is not None:
        f_active = _friction(friction.table("active", required=False))
        f_passive = _friction(friction.table("passive", required=False))
        f_coupling = _friction(friction.table("coupling", required=False))
        friction.finish()
    else:
        f_active = f_passive = f_coupling = JointFriction()
    leg = t.build(
        LegParameters,
        base=t.vector2("base"),
        psi=math.radians(t.number("psi_deg")),
        l1=t.number("l1"),
        l2=t.number("l2"),
        coupling=t.vector2("coupling"),
        active=_body(t.table("active")),
        passive=_body(t.table("passive")),
        friction_active=f_active,
        friction_passive=f_passive,
        friction_coupling=f_coupling,
        working_mode=t.integer("working_mode", 1),
    )
    t.finish()
    return leg


def _full_set(t: _Table) -> RobotParameters:
    legs = t.tables("legs")
    if len(legs) != 3:
        raise t.error(f"'{t.where('legs')}' must list exactly 3 legs, got {len(legs)}")
    params = t.build(
        RobotParameters,
        legs=tuple(_leg(leg) for leg in legs),
        platform=_body(t.table("platform")),
        coulomb_deadband=t.number("coulomb_deadband", 0.01),
    )
    t.finish()
    return params


def _errors(t: _Table | None) -> ParameterErrors:
    if t is None:
        return ParameterErrors()
    errors = t.build(
        ParameterErrors,
        base_position=t.number("base_position", 0.0),
        psi=math.radians(t.number("psi_deg", 0.0)),
        link_length=t.number("link_length", 0.0),
        coupling_position=t.number("coupling_position", 0.0),
        mass_relative=t.number("mass_relative", 0.0),
        com_position=t.number("com_position", 0.0),
        inertia_relative=t.number("inertia_relative", 0.0),
        viscous_relative=t.number("viscous_relative", 0.0),
        coulomb_relative=t.number("coulomb_relative", 0.0),
    )
    t.finish()
    return errors


def _read(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file; pass the path of a robot TOML file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory; pass the path of a robot TOML file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None


def load_robot_sets(path: str | Path) -> dict[str, RobotParameters]:
    """Load every parameter set of a robot TOML file.

    Parameters
    ----------
    path : str or Path
        The TOML file, for example ``configs/imes_3rrr.toml``.

    Returns
    -------
    dict of str to RobotParameters
        The sets by name, in file order.

    Raises
    ------
    ConfigError
        For a missing file, invalid TOML, or an unknown, missing or mistyped key (the
        message names the key and the file), or a set derived from an unknown set.
    """
    path = Path(path)
    data = _read(path)
    if not data:
        raise ConfigError(f"{path}: holds no parameter set; add a [model] table")
    tables = {}
    for name, value in data.items():
        if not isinstance(value, dict):
            raise ConfigError(
                f"{path}: top-level key '{name}' must be a parameter-set table like [model]"
            )
        tables[name] = _Table(value, name, str(path))
    sets: dict[str, RobotParameters] = {}
    pending = dict(tables)
    while pending:
        progress = False
        for name, t in list(pending.items()):
            if "derive_from" not in t.data:
                if "seed" in t.data or "errors" in t.data:
                    raise t.error(
                        f"[{name}] has 'seed' or 'errors' but no 'derive_from'; name the set "
                        'it deviates from, for example derive_from = "model"'
                    )
                sets[name] = _full_set(t)
            else:
                source = t.string("derive_from")
                if source not in tables:
                    raise t.error(
                        f"'{name}.derive_from' names the unknown set '{source}'; known sets: "
                        f"{', '.join(tables)}"
                    )
                if source not in sets:
                    continue
                seed = t.integer("seed")
                errors = _errors(t.table("errors", required=False))
                t.finish()
                sets[name] = perturb(sets[source], errors, seed)
            del pending[name]
            progress = True
        if not progress:
            raise ConfigError(
                f"{path}: the sets {', '.join(pending)} derive from each other in "
                "a cycle; let one of them be written out in full"
            )
    return {name: sets[name] for name in tables}


def load_robot(path: str | Path, name: str = "model") -> RobotParameters:
    """Load one parameter set of a robot TOML file.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    name : str
        The set, for example ``"model"`` (the controller's) or ``"plant"`` (the simulator's).

    Returns
    -------
    RobotParameters
        The parameters.

    Raises
    ------
    ConfigError
        As :func:`load_robot_sets`, or if the file has no set of that name.
    """
    sets = load_robot_sets(path)
    if name not in sets:
        raise ConfigError(f"{path}: has no parameter set '{name}'; it has: {', '.join(sets)}")
    return sets[name]
