"""Configuration of the 1 kHz contact monitor: the decision policy and the input checks."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import tomli_w

from prcontact.control.reactions import CLASS_REACTIONS
from prcontact.errors import ConfigError
from prcontact.monitor.networks import ExportedModel, load_model
from prcontact.monitor.policy import (
    HARM_CLASSES,
    ExpectedHarmPolicy,
    OutcomePolicy,
    Policy,
    ThresholdPolicy,
)
from prcontact.tomlio import load_file

# the policies a monitor file can name (prcontact.monitor.policy)
POLICY_KINDS = ("threshold", "expected_harm", "outcome")
# what the monitor does when no class is confident by the deadline
FALLBACKS = ("retraction", "zero_g")

# a tick at the deadline is still within it: times since detection are differences of
# time stamps, off by rounding (0.1 s can come out as 0.10000000000000009 s)
DEADLINE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class HarmTable:
    """How often each reaction harms each true class: one row per class, the reactions
    ``retraction``, ``structure_opening_1`` .. ``_3`` in that order (each in [0, 1]).

    ``prcontact compare`` learns it from the counterfactual outcomes of a dataset
    (``results/compare/monitor_expected_harm.toml``).
    """

    collision: tuple[float, float, float, float]
    clamping_1: tuple[float, float, float, float]
    clamping_2: tuple[float, float, float, float]
    clamping_3: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        for name in HARM_CLASSES:
            if not all(0.0 <= h <= 1.0 for h in getattr(self, name)):
                raise ConfigError(
                    f"harm.{name} = {list(getattr(self, name))}: each entry is the share of "
                    f"{name} contacts that a reaction ({', '.join(CLASS_REACTIONS)}) harms, "
                    "in [0, 1]"
                )

    def rows(self) -> tuple[tuple[float, ...], ...]:
        """The table as rows.

        Returns
        -------
        tuple of tuple of float
            ``(4, 4)``: rows :data:`~prcontact.monitor.policy.HARM_CLASSES`.
        """
        return tuple(getattr(self, name) for name in HARM_CLASSES)


@dataclass(frozen=True)
class DecisionConfig:
    """The decision policy the monitor streams, and its deadline.

    A policy is a ``kind`` and its parameters (:meth:`policy` builds the object of
    :mod:`prcontact.monitor.policy`, the same one ``prcontact compare`` scores). From the
    detection on, each detected tick gives ``p(clamping)``; with ``evidence`` the
    decision uses the running mean of its logits since the detection (the ``temporal``
    policies of ``prcontact compare``). A collision below ``t_low``, a clamping above
    ``t_high``; in between the monitor waits, and falls back once ``deadline`` has passed
    since the detection.

    ``expected_harm`` instead reacts with the reaction of least expected cost under the
    class and chain probabilities (:class:`~prcontact.monitor.policy.ExpectedHarmPolicy`),
    from ``harm`` and ``price``; it ignores the thresholds. ``outcome`` reacts at the
    first classified tick with the reaction, zero-g included, of least expected outcome
    for the person (:class:`~prcontact.monitor.policy.OutcomePolicy`), from the outcome
    model (``MonitorConfig.outcome_model``) and ``price``.

    Parameters
    ----------
    kind : str
        The policy: ``threshold``, ``expected_harm`` or ``outcome``.
    t_low : float
        Retract where ``p(clamping) < t_low`` (at most 0.5).
    t_high : float
        Open the structure where ``p(clamping) > t_high`` (at least 0.5).
    evidence : bool
        Decide on the evidence since detection instead of the tick alone.
    deadline : float
        Longest wait after detection (s); 0 decides at the detection tick (the fallback
        where the first evidence is not sure). At most
        ``prcontact.safety.per_contact.DEADLINE`` is scored offline.
    fallback : str
        What the robot does when no class is confident by the deadline: ``retraction``
        (back along the commanded path: the collision's reaction, and it frees most
        clampings, which the path closed; zero-g where it has no direction or no reach)
        or ``zero_g`` (the seed paper's fallback, which leaves a clamped hand clamped).
        A fault (a bad measurement, a failed model) is always zero-g with zero torque.
    harm : HarmTable, optional
        ``expected_harm``: how often each reaction harms each class.
    price : float, optional
        ``expected_harm``: how many optimal reactions one harmful reaction costs;
        ``outcome``: how many missed release deadlines one harmful reaction costs.

    Notes
    -----
    The defaults are ``prcontact compare``'s recommendation (``compare/monitor.toml``)
    on the predictions of held-out blocks of configurations of the default campaign, one
    decision per contact, for the time-course ensemble (the deployed networks meet
    configurations they were not trained on, as those predictions did); the report gives
    its figures.
    A retraction retraces the commanded motion, which also opens a clamping, so a
    contact that is not clearly a clamping is retracted from (``t_low = 0.5``), and at
    once (``deadline = 0``): waiting presses the person, and at up to 1.5 m/s the robot
    is still closing while it waits.
    """

    kind: str = "threshold"
    t_low: float = 0.5
    t_high: float = 0.95
    evidence: bool = True
    deadline: float = 0.0
    fallback: str = "retraction"
    harm: HarmTable | None = None
    price: float | None = None

    def policy(self, outcome_model: ExportedModel | None = None) -> Policy:
        """The policy object the monitor streams (and offline evaluation scores).

        Parameters
        ----------
        outcome_model : ExportedModel, optional
            The loaded outcome model (``outcome`` needs it).

        Returns
        -------
        ThresholdPolicy or ExpectedHarmPolicy or OutcomePolicy
            A new one, reset.

        Raises
        ------
        ValueError
            For ``outcome`` without an outcome model, or with one that does not fit.
        """
        if self.kind == "expected_harm":
            return ExpectedHarmPolicy(self.harm.rows(), self.price, evidence=self.evidence)
        if self.kind == "outcome":
            if outcome_model is None:
                raise ConfigError(
                    "decision.kind = 'outcome' needs its outcome model: set outcome_model to "
                    "its file in the models directory (prcontact train writes it)"
                )
            return OutcomePolicy(outcome_model, self.price, evidence=self.evidence)
        return ThresholdPolicy(self.t_low, self.t_high, evidence=self.evidence)

    def __post_init__(self) -> None:
        if self.kind not in POLICY_KINDS:
            raise ConfigError(
                f"decision.kind = '{self.kind}' is unknown; choose one of "
                f"{', '.join(POLICY_KINDS)}"
            )
        if not 0.0 <= self.t_low <= 0.5 <= self.t_high <= 1.0:
            raise ConfigError(
                "decision thresholds need 0 <= t_low <= 0.5 <= t_high <= 1, got "
                f"t_low = {self.t_low}, t_high = {self.t_high}"
            )
        if self.fallback not in FALLBACKS:
            raise ConfigError(
                f"decision.fallback = '{self.fallback}' is unknown; choose one of "
                f"{', '.join(FALLBACKS)}"
            )
        if not (math.isfinite(self.deadline) and self.deadline >= 0.0):
            raise ConfigError(f"decision.deadline = {self.deadline} must be >= 0 s")
        if self.kind == "expected_harm" and (self.harm is None or self.price is None):
            raise ConfigError(
                "decision.kind = 'expected_harm' needs a [decision.harm] table and "
                "decision.price; prcontact compare writes both, learned from a dataset "
                "(results/compare/monitor_expected_harm.toml)"
            )
        if self.kind == "outcome" and self.price is None:
            raise ConfigError(
                "decision.kind = 'outcome' needs decision.price; prcontact compare writes it "
                "with the outcome model (results/compare/monitor_outcome.toml)"
            )
        if self.price is not None and not self.price >= 0.0:
            raise ConfigError(f"decision.price = {self.price} must be >= 0")
        if self.kind == "outcome" and not math.isfinite(self.price):
            raise ConfigError(f"decision.price = {self.price} must be finite for 'outcome'")


@dataclass(frozen=True)
class CheckConfig:
    """What a valid measurement is; anything else latches the zero-g fallback.

    Parameters
    ----------
    active_range_deg : tuple of float
        Allowed active joint angles (deg).
    passive_range_deg : tuple of float
        Allowed passive joint angles (deg): the working mode ``qp in (0, 180)`` deg,
        with a margin.
    torque_limit : float
        Largest plausible measured motor torque (N m).
    max_tick_gap : float
        Largest time-stamp step, in sample times: above it ticks were lost.
    encoder_tolerance_deg : float
        Largest difference between the passive encoders and the passive angles of the
        forward kinematics of the active ones (deg); model error and the 14-bit encoders
        keep it far below.
    coupling_tolerance : float
        Largest misfit of the coupling points that each leg's own two encoders place
        (``C_i = B_i + l1 u(qa_i) + l2 u(qa_i + qp_i)``) against the platform's rigid
        triangle: the largest error of a side ``|C_i - C_j|`` (m). It does not depend on
        the forward kinematics, so it also sees a slipped active encoder at poses where
        the forward kinematics absorbs the slip (``benchmarks/encoder_checks.py``).
    """

    active_range_deg: tuple[float, float] = (-180.0, 180.0)
    passive_range_deg: tuple[float, float] = (5.0, 175.0)
    torque_limit: float = 60.0
    max_tick_gap: float = 1.5
    encoder_tolerance_deg: float = 1.0
    coupling_tolerance: float = 0.003

    def __post_init__(self) -> None:
        for name in ("active_range_deg", "passive_range_deg"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ConfigError(f"checks.{name} = [{lo}, {hi}] must be increasing")
        if not self.torque_limit > 0.0:
            raise ConfigError(f"checks.torque_limit = {self.torque_limit} must be > 0 N m")
        if not self.max_tick_gap > 1.0:
            raise ConfigError(f"checks.max_tick_gap = {self.max_tick_gap} must be > 1 tick")
        if not self.encoder_tolerance_deg > 0.0:
            raise ConfigError(
                f"checks.encoder_tolerance_deg = {self.encoder_tolerance_deg} must be > 0 deg"
            )
        if not self.coupling_tolerance > 0.0:
            raise ConfigError(
                f"checks.coupling_tolerance = {self.coupling_tolerance} must be > 0 m"
            )


@dataclass(frozen=True)
class MonitorConfig:
    """The monitor's settings (its stack's are ``configs/stack.toml``).

    Parameters
    ----------
    decision : DecisionConfig
        The policy (thresholds or expected harm), evidence, deadline.
    checks : CheckConfig
        Input checks.
    contact_models : tuple of str
        Model files of the contact-type network (relative to the models directory); with
        several, their mean ``p(clamping)`` (a deep ensemble). Default: the five members
        of the time-course network's ensemble that ``prcontact train`` writes.
    chain_model : str
        Model file of the chain network.
    outcome_model : str
        Model file of the outcome model (relative to the models directory), for
        ``decision.kind = 'outcome'``; ``prcontact compare`` writes it beside its
        ``monitor_outcome.toml``, which names it from the models directory of
        ``make reproduce``.
    """

    decision: DecisionConfig = field(default_factory=DecisionConfig)
    checks: CheckConfig = field(default_factory=CheckConfig)
    contact_models: tuple[str, ...] = tuple(
        f"contact_type_time_course_member_{m}.json" for m in range(1, 6)
    )
    chain_model: str = "chain.json"
    outcome_model: str = ""

    def __post_init__(self) -> None:
        if not self.contact_models:
            raise ConfigError("contact_models needs at least one model file")
        if self.decision.kind == "outcome" and not self.outcome_model:
            raise ConfigError(
                "decision.kind = 'outcome' needs outcome_model, the outcome model's file "
                "(prcontact compare writes it: results/compare/outcome_model.json)"
            )

    def model_files(self) -> tuple[str, ...]:
        """Every model file the monitor reads, relative to the models directory.

        Returns
        -------
        tuple of str
            The contact-type models, the chain model and, for ``outcome``, its model.
        """
        outcome = (self.outcome_model,) if self.decision.kind == "outcome" else ()
        return (*self.contact_models, self.chain_model, *outcome)

    def to_toml(self, header: str = "") -> str:
        """The configuration as a monitor file that :func:`load_monitor_config` reads back
        equal: every setting written, none left to a default.

        Parameters
        ----------
        header : str
            Text for the file's opening comment (one ``#`` line per line of it).

        Returns
        -------
        str
            The TOML document.
        """

        def present(value):  # TOML has no null: an unset option is left out
            if isinstance(value, dict):
                return {k: present(v) for k, v in value.items() if v is not None}
            return list(value) if isinstance(value, tuple) else value

        comment = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
        return comment + tomli_w.dumps(present(asdict(self)))


def require_model_files(models: str | Path, config: MonitorConfig) -> None:
    """A missing or damaged model file is an error for a job (the monitor itself would
    only fall back at every tick).

    Parameters
    ----------
    models : str or Path
        Models directory.
    config : MonitorConfig
        The monitor's settings (its model files).

    Raises
    ------
    ConfigError
        Naming the first missing file and how to make it.
    ModelFileError
        Naming the first file that is not a valid model.
    """
    models = Path(models)
    for name in config.model_files():
        if not (models / name).is_file():
            raise ConfigError(
                f"{models / name}: no model file; train one with prcontact train --out {models}"
            )
    for name in config.model_files():
        load_model(models / name)


def decision_differences(config: MonitorConfig, other: MonitorConfig) -> list[str]:
    """Where two monitor files decide differently: their networks and their ``[decision]``
    tables (the input checks are not a recommendation).

    Parameters
    ----------
    config, other : MonitorConfig
        The two configurations.

    Returns
    -------
    list of str
        One ``key: value != value`` line per difference; empty if they decide alike.
    """
    out = []
    if config.contact_models != other.contact_models:
        out.append(
            f"contact_models: {list(config.contact_models)} != {list(other.contact_models)}"
        )
    if config.outcome_model != other.outcome_model:
        out.append(f"outcome_model: {config.outcome_model!r} != {other.outcome_model!r}")
    for f in fields(DecisionConfig):
        a, b = getattr(config.decision, f.name), getattr(other.decision, f.name)
        if a != b:
            out.append(f"decision.{f.name}: {a!r} != {b!r}")
    return out


def load_monitor_config(path: str | Path) -> MonitorConfig:
    """Load a monitor configuration from TOML; absent keys keep their defaults.

    Parameters
    ----------
    path : str or Path
        The file, for example ``configs/monitor.toml``.

    Returns
    -------
    MonitorConfig
        The configuration.

    Raises
    ------
    ConfigError
        For an unknown, missing or mistyped key (naming the key and the file).
    """
    return load_file(MonitorConfig, path)
