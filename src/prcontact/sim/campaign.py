"""Experiment campaigns: a catalogue of scenarios, each run into one contact event.

A campaign (``configs/campaign.toml``) draws joint-angle configurations over the
workspace, or lists them (``configs/paper.toml``, the seed paper's three): the poses where
contacts happen. Per configuration it has the cases: a collision with each of the seven
robot bodies and a clamping of each chain (the seed's 3 x 10 cases). Each case is
repeated; each repetition draws, from its own seed, the body part, the point along the
link, the approach direction and speed and the controller stiffness within the
configured ranges.

A run moves the platform through the configuration, so the contact happens there; the
robot goes on with its motion (no reaction) until the contact ends, the stack's hard
limit switches it to zero-g, or the recording window closes. Beyond the paper, at a set
of decision instants after detection the simulator state is forked and each reaction
(retraction, structure opening of each chain, zero-g) is run for a while, recording what
would really have happened: the counterfactual outcomes.
"""

from __future__ import annotations

import functools
import math
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from prcontact.control.config import OPENING_VARIANTS
from prcontact.data.outcome import RELEASE_FORCE
from prcontact.errors import ConfigError, KinematicsError, ScenarioError
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters
from prcontact.sim.config import BenchConfig
from prcontact.sim.mjcf import robot_geoms
from prcontact.sim.scenario import (
    MAX_SPEED,
    ContactSpec,
    Scenario,
    closing_direction,
    place_body_part,
    planned_motion,
)
from prcontact.sim.workspace import Workspace
from prcontact.tomlio import Table, load_dataclass, read_toml

COLLISION_TARGETS = tuple(robot_geoms())
CLAMPING_TARGETS = ("leg1", "leg2", "leg3")


@dataclass(frozen=True)
class Configuration:
    """A joint-angle configuration: the platform pose where the contacts happen.

    Parameters
    ----------
    name : str
        Its name (a label of the data).
    xy : tuple of float
        Platform position (m).
    phi_deg : float
        Platform angle (deg).
    """

    name: str
    xy: tuple[float, float]
    phi_deg: float = 0.0

    @property
    def pose(self) -> np.ndarray:
        """``[x, y, phi]`` (m, m, rad)."""
        return np.array([self.xy[0], self.xy[1], math.radians(self.phi_deg)])


@dataclass(frozen=True)
class Ranges:
    """What each repetition of a case draws (uniformly) from its seed.

    Parameters
    ----------
    speed : tuple of float
        Largest translational speed of the motion (m/s).
    stiffness : tuple of float
        Translational controller stiffness (N/m); the rotational one keeps the seed's
        ratio 85 N m/rad per 2000 N/m.
    contact_point : tuple of float
        Collision with a link: where along it, as a fraction of its length.
    approach_spread_deg : float
        Clamping: the approach direction deviates from the direction that closes the
        chain most directly by up to this angle. Collisions approach from any direction
        that lets the target body meet the body part first.
    collision_body_parts : tuple of str
        Body parts drawn for collisions (clampings are of a hand).
    speed_reached_within : float
        Share of ``recording.approach`` within which the motion reaches its speed: a run
        too fast for the stack's acceleration to do so accelerates at ``speed^2 / (2
        share approach)`` instead.
    """

    speed: tuple[float, float] = (0.05, 1.5)
    stiffness: tuple[float, float] = (100.0, 2000.0)
    contact_point: tuple[float, float] = (0.25, 0.85)
    approach_spread_deg: float = 30.0
    collision_body_parts: tuple[str, str, str] = ("hand", "lower_arm", "upper_arm")
    speed_reached_within: float = 0.6


@dataclass(frozen=True)
class Recording:
    """What a run records.

    Parameters
    ----------
    pre_contact : float
        Seconds of motion recorded before the first contact.
    window : float
        Seconds recorded after detection (less if the contact ends before).
    after_release : float
        Seconds recorded after the contact ends.
    approach : float
        Path length of the motion before the configuration (m).
    follow_through : float
        Path length of the commanded motion beyond it (m).
    """

    pre_contact: float = 0.2
    window: float = 0.5
    after_release: float = 0.05
    approach: float = 0.1
    follow_through: float = 0.15


@dataclass(frozen=True)
class Counterfactuals:
    """The what-if branches run from decision instants after detection.

    Parameters
    ----------
    enabled : bool
        Whether to run them.
    step : float
        Spacing of the decision instants (s).
    horizon : float
        Last decision instant after detection (s).
    duration : float
        How long each reaction is simulated (s): long enough to see a clamped hand freed.
    margin : float
        A reaction *raises* the force if its peak exceeds the force at the decision
        instant by more than this (N); the harm labels use the same margin against the
        fallback's branch.
    release_force : float
        The contact has ended once its force stays below this (N) for the rest of the
        branch.
    opening_variants : tuple of str
        The structure-opening variants branched (``chain_joints``, ``platform_rotation``),
        so that they can be compared on the same contacts; the stack's own variant is the
        one the labels use by default.
    """

    enabled: bool = True
    step: float = 0.02
    horizon: float = 0.1
    duration: float = 0.5
    margin: float = 2.0
    release_force: float = RELEASE_FORCE
    opening_variants: tuple[str, ...] = OPENING_VARIANTS

    def __post_init__(self) -> None:
        if not (self.step > 0.0 and self.horizon >= 0.0 and self.duration > 0.0):
            raise ConfigError(
                "counterfactuals: step and duration must be > 0 and horizon >= 0 (s)"
            )
        if not (self.margin >= 0.0 and self.release_force > 0.0):
            raise ConfigError("counterfactuals: margin must be >= 0 and release_force > 0 (N)")
        unknown = [v for v in self.opening_variants if v not in OPENING_VARIANTS]
        if unknown or not self.opening_variants:
            raise ConfigError(
                f"counterfactuals.opening_variants = {list(self.opening_variants)}: choose one "
                f"or more of {', '.join(OPENING_VARIANTS)}"
            )

    @property
    def decision_offsets(self) -> np.ndarray:
        """Decision instants after detection (s)."""
        n = round(self.horizon / self.step)
        return np.arange(n + 1) * self.step


@dataclass(frozen=True)
class CampaignConfig:
    """A campaign: configurations x cases x repetitions.

    Parameters
    ----------
    name : str
        Its name.
    seed : int
        Master seed; every run derives its own from it and its place in the catalogue.
    repetitions : int
        Runs per configuration and case.
    robot : str
        Robot file (``model`` and ``plant`` sets), relative to the campaign file.
    bench : str
        Bench file, relative to the campaign file.
    configurations : tuple of Configuration
        The poses (drawn ones where ``workspace`` is given).
    collisions : tuple of str
        Robot bodies met by collisions (:func:`~prcontact.sim.mjcf.robot_geoms`).
    clampings : tuple of str
        Chains clamped (``leg1`` ... ``leg3``).
    workspace : Workspace or None
        Draw the configurations over the workspace (the default;
        :mod:`prcontact.sim.workspace`): :func:`prcontact.sim.runner.load_inputs` draws
        them into ``configurations``, and the campaign records them. None for the listed
        ``configurations`` alone.
    ranges, recording, counterfactuals : dataclass
        See the classes.
    """

    name: str = "default"
    seed: int = 2024
    repetitions: int = 2
    robot: str = "imes_3rrr.toml"
    bench: str = "bench.toml"
    configurations: tuple[Configuration, ...] = ()
    collisions: tuple[str, ...] = COLLISION_TARGETS
    clampings: tuple[str, ...] = CLAMPING_TARGETS
    ranges: Ranges = field(default_factory=Ranges)
    recording: Recording = field(default_factory=Recording)
    counterfactuals: Counterfactuals = field(default_factory=Counterfactuals)
    workspace: Workspace | None = field(default_factory=Workspace)

    def __post_init__(self) -> None:
        if self.repetitions < 1:
            raise ConfigError("campaign.repetitions must be >= 1")
        names = [c.name for c in self.configurations]
        if not names and self.workspace is None:
            raise ConfigError("a campaign needs [[configurations]] or a [workspace] table")
        if len(set(names)) != len(names):
            raise ConfigError(f"campaign.configurations need unique names, got {names}")
        for target in self.collisions:
            if target not in COLLISION_TARGETS:
                raise ConfigError(
                    f"campaign.collisions: unknown robot body '{target}'; choose from "
                    f"{', '.join(COLLISION_TARGETS)}"
                )
        for target in self.clampings:
            if target not in CLAMPING_TARGETS:
                raise ConfigError(
                    f"campaign.clampings: unknown chain '{target}'; choose from "
                    f"{', '.join(CLAMPING_TARGETS)}"
                )
        lo, hi = self.ranges.speed
        if not 0.0 < lo <= hi <= MAX_SPEED:
            raise ConfigError(f"ranges.speed must satisfy 0 < low <= high <= {MAX_SPEED} m/s")
        if not 0.0 < self.ranges.speed_reached_within <= 1.0:
            raise ConfigError("ranges.speed_reached_within must be in (0, 1]")

    def quick(self) -> CampaignConfig:
        """A small campaign for smoke runs: the first two configurations, one repetition
        (two, so that a classifier can still be tested on a configuration it did not see).

        Returns
        -------
        CampaignConfig
            The same cases of the first two configurations, once each.
        """
        return replace(self, repetitions=1, configurations=self.configurations[:2])


@dataclass(frozen=True)
class Run:
    """One run of a campaign: its place in the catalogue and its scenario.

    Parameters
    ----------
    event_id : int
        Index of the run in the catalogue (its contact event's id).
    configuration : str
        Configuration name.
    case : str
        ``collision_<body>`` or ``clamping_<chain>``.
    repetition : int
        Repetition index.
    scenario : Scenario
        What is simulated.
    """

    event_id: int
    configuration: str
    case: str
    repetition: int
    scenario: Scenario


def load_campaign(path: str | Path) -> CampaignConfig:
    """Load a campaign file; absent keys keep their defaults.

    ``[[configurations]]`` entries have ``name``, ``xy`` and ``phi_deg``.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    CampaignConfig
        The campaign.

    Raises
    ------
    ConfigError
        For an unknown, missing or mistyped key, naming it and the file.
    """
    path = Path(path)
    data = dict(read_toml(path))
    configurations = workspace = None
    if "workspace" in data:
        if "configurations" in data:
            raise ConfigError(
                f"{path}: give [[configurations]] or [workspace], not both (a workspace "
                "draws its own configurations)"
            )
        t = Table({"workspace": data.pop("workspace")}, "", str(path)).table("workspace")
        workspace = t.build(
            Workspace,
            count=t.integer("count", Workspace.count),
            seed=t.integer("seed", Workspace.seed),
            radius=t.number("radius", Workspace.radius),
            phi_deg=t.vector("phi_deg", 2, Workspace.phi_deg),
            min_platform_measure=t.number("min_platform_measure", Workspace.min_platform_measure),
            min_leg_measure=t.number("min_leg_measure", Workspace.min_leg_measure),
        )
        t.finish()
    if "configurations" in data:
        table = Table({"configurations": data.pop("configurations")}, "", str(path))
        configurations = []
        for t in table.tables("configurations"):
            configurations.append(
                t.build(
                    Configuration,
                    name=t.string("name"),
                    xy=t.vector2("xy"),
                    phi_deg=t.number("phi_deg", 0.0),
                )
            )
            t.finish()
    config = load_dataclass(CampaignConfig, Table(data, "", str(path)))
    if configurations is not None:  # listed: nothing to draw
        config = Table({}, "configurations", str(path)).build(
            functools.partial(replace, config),
            configurations=tuple(configurations),
            workspace=None,
        )
    if workspace is not None:
        config = replace(config, workspace=workspace)
    return config


def _seed(master: int, *parts: object) -> int:
    """A run seed from the master seed and the run's place, stable across machines."""
    key = "/".join(str(p) for p in (master, *parts)).encode()
    return zlib.crc32(key)


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle), 0.0])


def _acceleration(speed: float, r: Ranges, rec: Recording, bench: BenchConfig) -> float | None:
    """The acceleration that reaches ``speed`` within ``r.speed_reached_within`` of the
    approach, where the stack's does not (None: the stack's)."""
    needed = speed**2 / (2.0 * r.speed_reached_within * rec.approach)
    return needed if needed > bench.stack.motion.acceleration[0] else None


def _well_conditioned(model: RobotModel, path: np.ndarray) -> bool:
    try:
        measure = model.singularity_measure(path[:, 1:4])
    except KinematicsError:  # out of reach or singular
        return False
    return bool(measure.platform.min() > 0.3 and measure.legs.min() > 0.15)


def make_run(
    config: CampaignConfig,
    event_id: int,
    configuration: Configuration,
    case: str,
    repetition: int,
    plant_model: RobotModel,
    bench: BenchConfig,
    max_attempts: int = 60,
) -> Run:
    """Draw the scenario of one run until its contact can be placed.

    Parameters
    ----------
    config : CampaignConfig
        The campaign.
    event_id : int
        The run's index.
    configuration : Configuration
        Where the contact happens.
    case : str
        ``collision_<body>`` or ``clamping_<chain>``.
    repetition : int
        Repetition index.
    plant_model : RobotModel
        The plant's geometry (placements are made in the real world).
    bench : BenchConfig
        Bench configuration.
    max_attempts : int
        Draws before giving up.

    Returns
    -------
    Run
        The run.

    Raises
    ------
    ScenarioError
        If no draw within ``max_attempts`` gives a placeable contact.
    """
    kind, target = case.split("_", 1)
    seed = _seed(config.seed, configuration.name, case, repetition)
    rng = np.random.default_rng(seed)
    r = config.ranges
    rec = config.recording
    x_c = configuration.pose
    reason = "no attempt"
    for attempt in range(max_attempts):
        speed = float(rng.uniform(*r.speed))
        k = float(rng.uniform(*r.stiffness))
        stiffness = (k, k, 85.0 * k / 2000.0)
        if kind == "collision":
            direction = _unit(rng.uniform(0.0, 2.0 * math.pi))
            part = str(rng.choice(r.collision_body_parts))
            s = float(rng.uniform(*r.contact_point))
        else:
            chain = CLAMPING_TARGETS.index(target)
            base = closing_direction(plant_model, x_c, chain)
            spread = math.radians(rng.uniform(-r.approach_spread_deg, r.approach_spread_deg))
            direction = _unit(math.atan2(base[1], base[0]) + spread)
            part, s = "hand", 0.5
        start = x_c - rec.approach * direction
        goal = x_c + rec.follow_through * direction
        name = f"{configuration.name}__{case}__r{repetition}"
        scenario = Scenario(
            name,
            tuple(start),
            tuple(goal),
            speed=speed,
            stiffness=stiffness,
            acceleration=_acceleration(speed, r, rec, bench),
            duration=1.0,
            seed=seed + attempt,
        )
        path = planned_motion(scenario, bench)
        if not _well_conditioned(plant_model, path):
            reason = "the motion comes near a singularity or out of reach"
            continue
        t_c = int(np.argmin(np.linalg.norm(path[:, 1:3] - x_c[:2], axis=1))) / (len(path) - 1)
        if not 0.05 < t_c < 0.95:
            reason = "the configuration is not inside the motion"
            continue
        contact = ContactSpec(kind, part, target, s=s, t_contact=t_c)
        duration = path[-1, 0] + rec.window + 0.3
        scenario = replace(scenario, contact=contact, duration=float(duration))
        try:
            place_body_part(scenario, plant_model, bench)
        except ScenarioError as e:
            reason = str(e)
            continue
        return Run(event_id, configuration.name, case, repetition, scenario)
    raise ScenarioError(
        f"{configuration.name} / {case} / repetition {repetition}: no placeable contact in "
        f"{max_attempts} draws (last: {reason}); widen the ranges or move the configuration"
    )


def catalogue(
    config: CampaignConfig, plant_params: RobotParameters, bench: BenchConfig
) -> list[Run]:
    """All runs of a campaign, in a fixed order (configuration, case, repetition).

    Parameters
    ----------
    config : CampaignConfig
        The campaign.
    plant_params : RobotParameters
        The plant's parameters.
    bench : BenchConfig
        Bench configuration.

    Returns
    -------
    list of Run
        The runs; their seeds depend only on the campaign seed and their place.

    Raises
    ------
    ConfigError
        If the campaign's workspace configurations are not drawn yet.
    """
    if not config.configurations:
        raise ConfigError(
            "the campaign's configurations are not drawn yet: load its file with "
            "prcontact.sim.runner.load_inputs, which draws them"
        )
    model = RobotModel(plant_params)
    cases = [f"collision_{t}" for t in config.collisions] + [
        f"clamping_{t}" for t in config.clampings
    ]
    runs = []
    for configuration in config.configurations:
        for case in cases:
            for repetition in range(config.repetitions):
                runs.append(
                    make_run(config, len(runs), configuration, case, repetition, model, bench)
                )
    return runs


__all__ = [
    "CampaignConfig",
    "Configuration",
    "Counterfactuals",
    "Ranges",
    "Recording",
    "Run",
    "catalogue",
    "load_campaign",
    "make_run",
]
