"""Configurations drawn over the robot's workspace, for campaigns beyond the paper's three.

A campaign file's ``[workspace]`` table asks for ``count`` configurations instead of a
list: platform poses ``(x, y, phi)`` from a scrambled Sobol sequence
(``scipy.stats.qmc``, space-filling) over the disk ``|p| <= radius`` and the angle range,
kept where the plant's own measure puts them away from both kinds of singularity and
where every case of the campaign can place its contact (as
:func:`prcontact.sim.campaign.make_run` places it). The draw depends only on the seed, so
a campaign's configurations are the same on every machine; the campaign records them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from scipy.stats import qmc

from prcontact.errors import ConfigError, KinematicsError, ScenarioError
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters
from prcontact.sim.config import BenchConfig


@dataclass(frozen=True)
class Workspace:
    """How many configurations to draw, and where.

    Parameters
    ----------
    count : int
        Configurations to keep.
    seed : int
        Seed of the scrambled Sobol sequence.
    radius : float
        Largest distance of the platform point from the origin (m).
    phi_deg : tuple of float
        Range of the platform angle (deg).
    min_platform_measure, min_leg_measure : float
        Smallest singularity measures at the pose
        (:class:`~prcontact.robot.kinematics.SingularityMeasure`; the motions through it
        are checked as every run's are).
    """

    count: int = 24
    seed: int = 0
    radius: float = 0.12
    phi_deg: tuple[float, float] = (-20.0, 20.0)
    min_platform_measure: float = 0.5
    min_leg_measure: float = 0.3

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ConfigError(f"workspace.count must be >= 1, got {self.count}")
        if not self.radius > 0.0:
            raise ConfigError(f"workspace.radius must be > 0 m, got {self.radius}")
        lo, hi = self.phi_deg
        if not lo <= hi:
            raise ConfigError(f"workspace.phi_deg needs low <= high, got {self.phi_deg}")


# candidates drawn at most, per configuration asked for
_TRIES = 64


def draw_configurations(
    workspace: Workspace, campaign, plant: RobotParameters, bench: BenchConfig
) -> tuple:
    """The campaign's configurations over the workspace.

    Parameters
    ----------
    workspace : Workspace
        What to draw.
    campaign : CampaignConfig
        The campaign (its cases and ranges decide whether a pose can take every contact).
    plant : RobotParameters
        The plant's parameters (contacts are placed in the real world).
    bench : BenchConfig
        The bench.

    Returns
    -------
    tuple of Configuration
        ``count`` configurations named ``w00``, ``w01``, ... in the order drawn.

    Raises
    ------
    ConfigError
        If the sequence gives too few usable poses (naming the keys to change).
    """
    from prcontact.sim.campaign import CLAMPING_TARGETS, Configuration, make_run

    model = RobotModel(plant)
    sampler = qmc.Sobol(d=3, scramble=True, seed=workspace.seed)
    lo, hi = workspace.phi_deg
    cases = [f"collision_{t}" for t in campaign.collisions] + [
        f"clamping_{t}" for t in campaign.clampings if t in CLAMPING_TARGETS
    ]
    kept: list = []
    drawn = 0
    while len(kept) < workspace.count and drawn < _TRIES * workspace.count:
        u = sampler.random(64)  # a power of two keeps the sequence balanced
        drawn += len(u)
        for ux, uy, uphi in u:
            xy = ((2.0 * ux - 1.0) * workspace.radius, (2.0 * uy - 1.0) * workspace.radius)
            if math.hypot(*xy) > workspace.radius:
                continue
            configuration = Configuration(
                f"w{len(kept):02d}",
                (round(xy[0], 4), round(xy[1], 4)),
                round(lo + (hi - lo) * uphi, 2),
            )
            if _usable(configuration, workspace, campaign, model, bench, cases, make_run):
                kept.append(configuration)
                if len(kept) == workspace.count:
                    break
    if len(kept) < workspace.count:
        raise ConfigError(
            f"workspace: only {len(kept)} of {workspace.count} configurations in {drawn} "
            "draws are away from singularities and take every contact; lower count, "
            "radius or the min_*_measure keys, or narrow phi_deg"
        )
    return tuple(kept)


def _usable(configuration, workspace, campaign, model, bench, cases, make_run) -> bool:
    try:
        measure = model.singularity_measure(configuration.pose)
    except KinematicsError:  # out of reach, or singular
        return False
    if not (
        float(measure.platform) >= workspace.min_platform_measure
        and float(measure.legs) >= workspace.min_leg_measure
    ):
        return False
    probe = replace(campaign, configurations=(configuration,))
    try:
        for case in cases:
            make_run(probe, 0, configuration, case, 0, model, bench)
    except ScenarioError:
        return False
    return True
