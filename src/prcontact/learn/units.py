"""The units the held-out evaluation holds out, one at a time: configurations, or spatial
blocks of them (:class:`~prcontact.learn.blocks.SpatialBlocks`).

Samples of one event are never split: a unit is whole configurations.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from prcontact.errors import DatasetError
from prcontact.learn.blocks import SpatialBlocks
from prcontact.learn.config import TrainingConfig
from prcontact.learn.features import add_time_course, check_time_course_history
from prcontact.robot.parameters import RobotParameters

UNIT = "held_out_unit"
"""The column of :attr:`HeldOutUnits.samples` that names each sample's unit (its
``configuration`` stays its own)."""


def classified_samples(samples: pd.DataFrame) -> pd.DataFrame:
    """The samples that enter classification: those the robot detects as contact
    (``|F_ext_hat,i| > eps_i``), as the 1 kHz monitor classifies them.

    The robot's own detection decides, not the truth: a detected tick where the body part
    has let go already (no contact point) is classified by the monitor, so it is scored
    too, with its own outcome (its labels judge a reaction from that state).

    Parameters
    ----------
    samples : pandas.DataFrame
        The dataset's samples table.

    Returns
    -------
    pandas.DataFrame
        Those rows (index kept).
    """
    return samples[samples["contact_detected"]]


@dataclass(frozen=True)
class HeldOutUnits:
    """The classified samples and the units held out in turn.

    Attributes
    ----------
    samples : pandas.DataFrame
        The classified samples with their time course and their unit (column
        :data:`UNIT`).
    names : tuple of str
        The units, sorted.
    by_blocks : bool
        Whether the units are spatial blocks of configurations (else configurations).
    """

    samples: pd.DataFrame
    names: tuple[str, ...]
    by_blocks: bool

    def of(self, unit: str) -> pd.DataFrame:
        """The samples of one unit.

        Parameters
        ----------
        unit : str
            One of :attr:`names`.

        Returns
        -------
        pandas.DataFrame
            Those rows of :attr:`samples`.
        """
        return self.samples[(self.samples[UNIT] == unit).to_numpy()]


def held_out_units(
    samples: pd.DataFrame, robot: RobotParameters, config: TrainingConfig
) -> HeldOutUnits:
    """The classified samples with their time course, and the units held out in turn.

    With ``config.cv_blocks`` below the number of configurations, the units are spatial
    blocks of configurations (:class:`~prcontact.learn.blocks.SpatialBlocks`); else the
    configurations.

    Parameters
    ----------
    samples : pandas.DataFrame
        Whole event logs.
    robot : RobotParameters
        The robot's model (the blocks' coupling radius).
    config : TrainingConfig
        ``cv_blocks``.

    Returns
    -------
    HeldOutUnits
        The samples and the units.

    Raises
    ------
    DatasetError
        With fewer than two units.
    """
    data = classified_samples(add_time_course(samples))
    check_time_course_history(samples, data.index)
    configurations = data["configuration"].to_numpy()
    by_blocks = 0 < config.cv_blocks < data["configuration"].nunique()
    if by_blocks:  # held-out blocks of nearby configurations
        # one seed for every training draw (whose random_state differs): the draws then
        # differ in their training only, on the same held-out units
        blocks = SpatialBlocks(config.cv_blocks, robot, random_state=0)
        units = blocks.blocks(data, configurations)
    else:
        units = data["configuration"].astype(str).to_numpy()
    data = data.assign(**{UNIT: units})
    names = tuple(sorted(data[UNIT].unique()))
    if len(names) < 2:
        raise DatasetError(
            "the held-out evaluation needs at least two configurations in the data, got "
            f"{list(names)}; run a campaign with more configurations (not --quick)"
        )
    return HeldOutUnits(data, names, by_blocks)


def training_samples(data: pd.DataFrame, held_out: str, decimate: int) -> pd.DataFrame:
    """The training samples when unit ``held_out`` is held out: every ``decimate``-th
    classified sample of the data, outside that unit.

    The samples are thinned before a unit is left out, so a sample is trained on in every
    split that trains on its unit, and two splits that train on the same units (an inner
    fold of one held-out unit and of another) train on the same samples: their fits are
    one (:func:`prcontact.learn.search.fit_unique`).

    Parameters
    ----------
    data : pandas.DataFrame
        The classified samples (:attr:`HeldOutUnits.samples`).
    held_out : str
        The unit left out.
    decimate : int
        Keep every ``decimate``-th sample.

    Returns
    -------
    pandas.DataFrame
        Those rows (index kept).
    """
    decimated = data.iloc[::decimate]
    return decimated[(decimated[UNIT] != held_out).to_numpy()]
