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

import math
from pathlib import Path

from prcontact.errors import ConfigError
from prcontact.robot.parameters import (
    BodyParameters,
    JointFriction,
    LegParameters,
    RobotParameters,
)
from prcontact.robot.perturbation import ParameterErrors, perturb
from prcontact.tomlio import Table, read_toml


def _body(t: Table) -> BodyParameters:
    body = t.build(
        BodyParameters, mass=t.number("mass"), com=t.vector2("com"), inertia=t.number("inertia")
    )
    t.finish()
    return body


def _friction(t: Table | None) -> JointFriction:
    if t is None:
        return JointFriction()
    f = t.build(JointFriction, viscous=t.number("viscous", 0.0), coulomb=t.number("coulomb", 0.0))
    t.finish()
    return f


def _leg(t: Table) -> LegParameters:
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


def _full_set(t: Table) -> RobotParameters:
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


def _errors(t: Table | None) -> ParameterErrors:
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
    data = read_toml(path)
    if not data:
        raise ConfigError(f"{path}: holds no parameter set; add a [model] table")
    tables = {}
    for name, value in data.items():
        if not isinstance(value, dict):
            raise ConfigError(
                f"{path}: top-level key '{name}' must be a parameter-set table like [model]"
            )
        tables[name] = Table(value, name, str(path))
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
