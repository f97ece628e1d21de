"""Realistic deviations between a robot and its model (calibration residuals, dynamics errors).

The simulated plant is built from a parameter set that differs from the controller's
model as a real robot does: its geometry is known only up to calibration residuals and
its rigid-body and friction parameters only up to identification errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from prcontact.errors import ConfigError
from prcontact.robot.parameters import BodyParameters, JointFriction, RobotParameters


@dataclass(frozen=True)
class ParameterErrors:
    """Bounds of the deviations, each drawn uniformly in ``[-bound, +bound]``.

    Parameters
    ----------
    base_position : float
        Each coordinate of each base joint ``B_i`` (m).
    psi : float
        Each leg angle ``psi_i`` (rad).
    link_length : float
        Each link length (m).
    coupling_position : float
        Each coordinate of each coupling point ``b_i`` (m).
    mass_relative : float
        Relative error of each body's mass.
    com_position : float
        Each coordinate of each body's centre of mass (m).
    inertia_relative : float
        Relative error of each body's inertia.
    viscous_relative, coulomb_relative : float
        Relative errors of each joint's viscous and Coulomb friction.
    """

    base_position: float = 0.0
    psi: float = 0.0
    link_length: float = 0.0
    coupling_position: float = 0.0
    mass_relative: float = 0.0
    com_position: float = 0.0
    inertia_relative: float = 0.0
    viscous_relative: float = 0.0
    coulomb_relative: float = 0.0

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"error bound {name} = {value!r} must be a finite number >= 0")
        for name in ("mass_relative", "inertia_relative", "viscous_relative", "coulomb_relative"):
            if getattr(self, name) >= 1.0:
                raise ConfigError(
                    f"error bound {name} must be < 1 (a relative error), got {getattr(self, name)}"
                )


def perturb(params: RobotParameters, errors: ParameterErrors, seed: int) -> RobotParameters:
    """Draw a robot that deviates from ``params`` within ``errors``.

    The same ``params``, ``errors`` and ``seed`` give the same robot on every machine
    (numpy's PCG64 generator).

    Parameters
    ----------
    params : RobotParameters
        The nominal robot (the model).
    errors : ParameterErrors
        Bounds of the deviations.
    seed : int
        Seed of the draw.

    Returns
    -------
    RobotParameters
        The deviating robot (the plant).
    """
    rng = np.random.default_rng(seed)

    def u(bound: float, size: int | None = None) -> float | np.ndarray:
        draw = rng.uniform(-bound, bound, size)
        return float(draw) if size is None else draw

    def body(b: BodyParameters) -> BodyParameters:
        dc = u(errors.com_position, 2)
        return BodyParameters(
            mass=b.mass * (1.0 + u(errors.mass_relative)),
            com=(b.com[0] + dc[0], b.com[1] + dc[1]),
            inertia=b.inertia * (1.0 + u(errors.inertia_relative)),
        )

    def friction(f: JointFriction) -> JointFriction:
        return JointFriction(
            viscous=f.viscous * (1.0 + u(errors.viscous_relative)),
            coulomb=f.coulomb * (1.0 + u(errors.coulomb_relative)),
        )

    legs = []
    for leg in params.legs:
        db = u(errors.base_position, 2)
        dcp = u(errors.coupling_position, 2)
        legs.append(
            replace(
                leg,
                base=(leg.base[0] + db[0], leg.base[1] + db[1]),
                psi=leg.psi + u(errors.psi),
                l1=leg.l1 + u(errors.link_length),
                l2=leg.l2 + u(errors.link_length),
                coupling=(leg.coupling[0] + dcp[0], leg.coupling[1] + dcp[1]),
                active=body(leg.active),
                passive=body(leg.passive),
                friction_active=friction(leg.friction_active),
                friction_passive=friction(leg.friction_passive),
                friction_coupling=friction(leg.friction_coupling),
            )
        )
    return replace(params, legs=tuple(legs), platform=body(params.platform))
