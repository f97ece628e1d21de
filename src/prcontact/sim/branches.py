"""Counterfactual branches of a run: at each decision instant after detection the closed
loop is forked once per reaction, which runs from there; when a run forks them, what each
did to the contact, and their 1 kHz logs for an animation."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from prcontact.control.interface import Reason
from prcontact.control.reactions import REACTIONS, Action, Reaction
from prcontact.data.outcome import RELEASE_HOLD, release_tick
from prcontact.errors import PlantError
from prcontact.sim.bench import ClosedLoop
from prcontact.sim.campaign import CampaignConfig, Counterfactuals
from prcontact.sim.recording import Recorder


@dataclass(frozen=True)
class BranchOutcome:
    """What a reaction did to the contact, from its decision instant on.

    Attributes
    ----------
    force_at_decision : float
        Contact force at the decision instant (N).
    peak, final, impulse : float
        Largest force from the decision instant on and force at the end (N), force-time
        integral over the branch (N s); NaN if the branch failed.
    release : float
        Time from the decision until the force falls below the release level and stays
        there for the hold time (s); 0 if it is below from the start, NaN if it never is.
    hard_limit : bool
        The stack's hard limit triggered.
    fraction : float
        Share of the reaction's motion commanded (NaN for none and zero-g).
    failure : str
        Empty, or why the plant's watchdogs stopped the branch.
    """

    force_at_decision: float
    peak: float
    final: float
    impulse: float
    release: float
    hard_limit: bool
    fraction: float = math.nan
    failure: str = ""

    @classmethod
    def from_forces(
        cls,
        force_at_decision: float,
        forces: np.ndarray,
        dt: float,
        release_force: float,
        hard_limit: bool,
        fraction: float = math.nan,
        release_hold: float = RELEASE_HOLD,
    ) -> BranchOutcome:
        """The outcome of a branch from its contact force after each tick.

        Parameters
        ----------
        force_at_decision : float
            Force at the decision instant (N).
        forces : numpy.ndarray
            Largest contact-point force after each tick of the branch (N).
        dt : float
            Tick (s).
        release_force : float
            Below this force the contact counts as ended (N).
        release_hold : float
            ... for at least this long (s): a rebound of the body part is a new contact.
        hard_limit : bool
            Whether the hard limit triggered.
        fraction : float
            The reaction's commanded share of its motion.

        Returns
        -------
        BranchOutcome
            The outcome.
        """
        f = np.concatenate([[force_at_decision], np.asarray(forces, dtype=float)])
        k = release_tick(f, release_force, round(release_hold / dt))
        release = float(k * dt) if k >= 0 else math.nan
        return cls(
            force_at_decision=float(force_at_decision),
            peak=float(f.max()),
            final=float(f[-1]),
            impulse=float(f[1:].sum() * dt),
            release=release,
            hard_limit=bool(hard_limit),
            fraction=float(fraction),
        )

    def row(self, margin: float, iso_limit: float) -> dict:
        """The counterfactual table's outcome columns.

        Parameters
        ----------
        margin : float
            A rise above the decision-instant force by more than this counts (N).
        iso_limit : float
            The body part's ISO/TS 15066 limit (N).

        Returns
        -------
        dict
            Column name to value.
        """
        return {
            "force_at_decision": self.force_at_decision,
            "peak_force": self.peak,
            "final_force": self.final,
            "impulse": self.impulse,
            "release_time": self.release,
            "raised_force": bool(self.peak > self.force_at_decision + margin),
            "exceeds_iso_limit": bool(self.peak > iso_limit),
            "hard_limit": self.hard_limit,
            "fraction": self.fraction,
            "failure": self.failure,
        }


def run_branch(
    loop: ClosedLoop,
    reaction: Reaction | None,
    cf: Counterfactuals,
    variant: str | None = None,
    log: tuple[Recorder, int, int] | None = None,
) -> BranchOutcome:
    """Fork the closed loop, command a reaction and run it for ``cf.duration``.

    Parameters
    ----------
    loop : ClosedLoop
        The loop at the decision instant (it is not changed).
    reaction : Reaction or None
        The reaction of the table; None goes on without one.
    cf : Counterfactuals
        Duration and release level.
    variant : str, optional
        The structure-opening variant to run (default: the stack's).
    log : tuple, optional
        ``(recorder, contact kind, chain)`` as for :meth:`ClosedLoop.run`: the branch's
        ticks go into the recorder's rows after the loop's tick, truth included.

    Returns
    -------
    BranchOutcome
        What happened; a branch the plant's watchdogs stopped has NaN forces and its
        ``failure``.
    """
    branch = loop.fork()
    branch.monitor = None  # the reaction alone: a monitor in the loop does not decide here
    branch.plant.true_wrench = log is not None  # else scored by its contact forces alone
    branch.hard_limit_seen = False
    stack = branch.stack
    if variant is not None and variant != stack.config.reactions.opening_variant:
        stack.config = replace(
            stack.config, reactions=replace(stack.config.reactions, opening_variant=variant)
        )
    force = float(loop.plant.contact_force[0])
    ticks = round(cf.duration / stack.config.dt)
    forces = np.zeros(ticks)
    if reaction is not None:
        stack.command(reaction.action, reaction.chain)
    try:
        branch.run(1, forces[:1], log=log)  # the reaction starts (0 where none is in reach)
        out = branch.output
        fraction = 0.0 if out.reason == Reason.OUT_OF_REACH else out.reaction_fraction
        branch.run(ticks - 1, forces[1:], log=log)
    except PlantError as e:
        nan = math.nan
        return BranchOutcome(force, nan, nan, nan, nan, branch.hard_limit_seen, failure=str(e))
    finally:
        branch.plant.release()
    return BranchOutcome.from_forces(
        force, forces, stack.config.dt, cf.release_force, branch.hard_limit_seen, fraction
    )


def branch_reactions(cf: Counterfactuals) -> list[tuple[Reaction, str]]:
    """The branches of one decision instant: every reaction, openings in every variant.

    Parameters
    ----------
    cf : Counterfactuals
        The opening variants.

    Returns
    -------
    list of (Reaction, str)
        Each reaction of :data:`~prcontact.control.reactions.REACTIONS` with its variant
        (empty but for the structure openings), in that order.
    """
    out = []
    for reaction in REACTIONS:
        if reaction.action == Action.STRUCTURE_OPENING:
            out += [(reaction, v) for v in cf.opening_variants]
        else:
            out.append((reaction, ""))
    return out


@dataclass(frozen=True)
class BranchSchedule:
    """Which branches a run forks, after which ticks, and how long it is simulated.

    Attributes
    ----------
    counterfactuals : Counterfactuals
        The campaign's settings of the branches.
    dt : float
        The stack's tick (s).
    branches : tuple of (Reaction, str)
        What each decision instant forks (:func:`branch_reactions`).
    offsets : tuple of int
        The decision instants, in ticks after detection, ascending (none where the
        counterfactuals are off).
    branch_ticks : int
        Ticks each branch runs.
    window_ticks : int
        Ticks recorded after detection.
    """

    counterfactuals: Counterfactuals
    dt: float
    branches: tuple[tuple[Reaction, str], ...]
    offsets: tuple[int, ...]
    branch_ticks: int
    window_ticks: int

    @classmethod
    def of(cls, campaign: CampaignConfig, dt: float) -> BranchSchedule:
        """The schedule of a campaign's runs.

        Parameters
        ----------
        campaign : CampaignConfig
            Its recording and counterfactual settings.
        dt : float
            The stack's tick (s).

        Returns
        -------
        BranchSchedule
            The schedule.
        """
        cf = campaign.counterfactuals
        offsets = np.round(cf.decision_offsets / dt).astype(int) if cf.enabled else []
        return cls(
            counterfactuals=cf,
            dt=dt,
            branches=tuple(branch_reactions(cf)),
            offsets=tuple(int(o) for o in offsets),
            branch_ticks=round(cf.duration / dt),
            window_ticks=round(campaign.recording.window / dt),
        )

    def stop(self, detection: int, n: int) -> int:
        """Where a detected run's simulation ends: after its recording window, or after
        its last branch's horizon if that is later.

        Parameters
        ----------
        detection : int
            The detecting tick.
        n : int
            The run's ticks.

        Returns
        -------
        int
            The tick it stops before, at most ``n``.
        """
        end = detection + self.window_ticks
        if self.offsets:
            end = max(end, detection + self.offsets[-1] + self.branch_ticks)
        return min(n, end + 1)

    def fork_ticks(self, detection: int, stop: int) -> list[int]:
        """The decision ticks of a run detected at ``detection`` before ``stop``.

        Parameters
        ----------
        detection : int
            The detecting tick.
        stop : int
            The tick the run stops before (:meth:`stop`).

        Returns
        -------
        list of int
            The ticks to fork the branches after, ascending.
        """
        return sorted({detection + o for o in self.offsets if detection + o < stop})


@dataclass
class Forks:
    """What a run with its branches found (:func:`run_with_branches`).

    Attributes
    ----------
    detection : int
        The tick that detected the contact, -1 if none did.
    outcomes : dict
        Decision tick -> ``[(reaction, variant, BranchOutcome)]`` in the order of the
        schedule's branches; the ticks ascending.
    logged_tick : int
        The decision tick whose branches were logged, -1 if none.
    recorders : dict
        ``(reaction name, variant)`` -> the log of that branch of ``logged_tick``.
    """

    detection: int = -1
    outcomes: dict[int, list[tuple[Reaction, str, BranchOutcome]]] = field(default_factory=dict)
    logged_tick: int = -1
    recorders: dict[tuple[str, str], Recorder] = field(default_factory=dict)


def run_with_branches(
    loop: ClosedLoop,
    schedule: BranchSchedule,
    log: tuple[Recorder, int, int],
    logged_decision: int | None = None,
) -> Forks:
    """Run the loop to the end, or from a detection to the schedule's stop, and fork the
    scheduled branches after each decision tick.

    Parameters
    ----------
    loop : ClosedLoop
        The loop, at its start.
    schedule : BranchSchedule
        The branches and when.
    log : tuple
        ``(recorder, contact kind, chain)`` of the run (:meth:`ClosedLoop.run`).
    logged_decision : int, optional
        Also log every branch of this decision instant (0: at detection).

    Returns
    -------
    Forks
        The detection, each branch's outcome, the logged branches.
    """
    found = Forks()
    fork_at: list[int] = []  # the ticks still to fork after
    stop = loop.n
    while loop.k < stop:
        if found.detection < 0:
            loop.run(stop - loop.k, log=log, until_detected=True)
            if not (loop.plant.touched and loop.output.contact):
                break  # no detection before the end of the run
            found.detection = loop.k - 1
            stop = schedule.stop(found.detection, loop.n)
            fork_at = schedule.fork_ticks(found.detection, stop)
        elif fork_at:
            loop.run(fork_at[0] + 1 - loop.k, log=log)
        else:
            loop.run(stop - loop.k, log=log)
        while fork_at and fork_at[0] == loop.k - 1:
            _fork(loop, schedule, log, found, logged=len(found.outcomes) == logged_decision)
            fork_at.pop(0)
    return found


def _fork(
    loop: ClosedLoop, schedule: BranchSchedule, log: tuple, found: Forks, logged: bool
) -> None:
    """Run every branch of the schedule from the loop's last tick into ``found``."""
    tick = loop.k - 1
    recorders = {}
    if logged:
        ticks = loop.k + schedule.branch_ticks
        recorders = {(r.name, v): Recorder(ticks) for r, v in schedule.branches}
        found.logged_tick, found.recorders = tick, recorders
    found.outcomes[tick] = [
        (
            r,
            v,
            run_branch(loop, r, schedule.counterfactuals, v or None, _log(recorders, r, v, log)),
        )
        for r, v in schedule.branches
    ]


def _log(recorders: dict, reaction: Reaction, variant: str, main: tuple) -> tuple | None:
    """The log of one branch where its recorder was asked for, else None."""
    recorder = recorders.get((reaction.name, variant))
    return None if recorder is None else (recorder, *main[1:])


def branch_logs(
    forks: Forks, columns: dict[str, np.ndarray], branch_ticks: int
) -> dict[tuple[str, str], pd.DataFrame]:
    """The 1 kHz logs of the logged decision instant's branches, from the tick after it.

    Parameters
    ----------
    forks : Forks
        The run's branches.
    columns : dict
        The run's log (:meth:`Recorder.columns`), for the branch going on.
    branch_ticks : int
        Ticks of each branch.

    Returns
    -------
    dict
        ``(reaction, variant)`` -> its log, as in the counterfactual rows (``("none",
        "")`` the run going on); empty if no branch was logged.
    """
    if not forks.recorders:
        return {}
    tick = forks.logged_tick
    after = slice(tick + 1, min(len(columns["t"]), tick + 1 + branch_ticks))
    logs = {("none", ""): pd.DataFrame({n: v[after] for n, v in columns.items()})}
    failed = {(r.name, v) for r, v, b in forks.outcomes[tick] if b.failure}
    for key, recorder in forks.recorders.items():
        branch = recorder.columns()
        # a branch the watchdogs stopped has its ticks before the fault (the row of the
        # tick that failed may be partly written)
        ticks = int(np.count_nonzero(branch["t"][tick + 1 :])) - (key in failed)
        done = slice(tick + 1, tick + 1 + max(ticks, 0))
        logs[key] = pd.DataFrame({n: v[done] for n, v in branch.items()})
    return logs


__all__ = [
    "BranchOutcome",
    "BranchSchedule",
    "Forks",
    "branch_logs",
    "branch_reactions",
    "run_branch",
    "run_with_branches",
]
