"""The expected-harm policy's offline side: its harm table, learned from counterfactual
outcomes, and its decisions over a grid of prices.

:class:`~prcontact.monitor.policy.ExpectedHarmPolicy` weighs each reaction's chance of
harming each class, ``harm[c, r]``. Here that table is learned from the danger labels of
training samples: the share of the samples of true class ``c`` (a collision, or a
clamping of chain k) whose danger table marks reaction ``r`` (by whichever definition
the policy is scored on; for ``harm``, the reaction's counterfactual branch raised the
force beyond the fallback's or exceeded the ISO/TS 15066 limit). The table needs no
classifier: it is what the reactions do to each class of contact.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from prcontact.control.reactions import CLASS_REACTIONS
from prcontact.monitor.policy import HARM_CLASSES
from prcontact.safety.labels import judge, true_choice

# prices of the family's grid (how many optimal reactions one harmful one costs): a sample
# switches between reacting and not at price = E_opt / E_harm of its best reaction, which
# spans decades; 0 always reacts, inf never does
PRICES = np.concatenate([[0.0], np.logspace(-2, 6, 49), [np.inf]])
# the prior of each entry: half a harmful and half a harmless sample (Jeffreys), so a
# class with no training sample is neither safe nor certain harm
_PRIOR_HARMFUL, _PRIOR_SAMPLES = 0.5, 1.0


def harm_table(samples: pd.DataFrame, danger: pd.DataFrame) -> np.ndarray:
    """How often each reaction harms each class of contact, from labelled samples.

    Parameters
    ----------
    samples : pandas.DataFrame
        Samples with the true ``contact_type``, ``chain`` and ``sample`` (a row of
        ``danger``).
    danger : pandas.DataFrame
        A danger table.

    Returns
    -------
    numpy.ndarray
        ``(4, 4)``: rows :data:`~prcontact.monitor.policy.HARM_CLASSES`, columns
        :data:`~prcontact.control.reactions.CLASS_REACTIONS`; the posterior mean share of
        harmed samples under a Jeffreys prior.
    """
    labels = danger.loc[samples["sample"].to_numpy(), list(CLASS_REACTIONS)].to_numpy(float)
    row = true_choice(samples)
    harmed = np.zeros((len(HARM_CLASSES), len(CLASS_REACTIONS)))
    np.add.at(harmed, row, labels)
    count = np.bincount(row, minlength=len(HARM_CLASSES))[:, None]
    return (harmed + _PRIOR_HARMFUL) / (count + _PRIOR_SAMPLES)


def encode_harm_table(harm: np.ndarray) -> str:
    """A harm table as JSON (a row of the tuned tables keeps the one it was tuned with).

    Parameters
    ----------
    harm : numpy.ndarray
        ``(4, 4)``.

    Returns
    -------
    str
        Nested lists, rounded to 1e-6.
    """
    return json.dumps(np.round(np.asarray(harm), 6).tolist())


def decode_harm_table(text: str) -> np.ndarray:
    """The inverse of :func:`encode_harm_table`.

    Parameters
    ----------
    text : str
        JSON of nested lists.

    Returns
    -------
    numpy.ndarray
        ``(4, 4)``.
    """
    return np.array(json.loads(text), dtype=float)


def reaction_outcome_matrix(samples: pd.DataFrame, danger: pd.DataFrame) -> np.ndarray:
    """What each class-specific reaction would do to each sample.

    Parameters
    ----------
    samples : pandas.DataFrame
        Samples (true class and chain, ``sample``).
    danger : pandas.DataFrame
        A danger table.

    Returns
    -------
    numpy.ndarray
        ``(N, 4, 3)`` booleans: reactions :data:`CLASS_REACTIONS` x [optimal, dangerous,
        less dangerous].
    """
    table = danger.loc[samples["sample"].to_numpy()]
    found = []
    for name in CLASS_REACTIONS:
        o = judge(samples, table, np.full(len(samples), name))
        found.append(np.column_stack([o.optimal, o.dangerous, o.less_dangerous]))
    return np.stack(found, axis=1)


def outcome_codes(outcomes: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """The outcome of each sample at each price: 0 optimal, 1 dangerous, 2 less
    dangerous, 3 no reaction (the fallback).

    Parameters
    ----------
    outcomes : numpy.ndarray
        ``(N, 4, 3)`` from :func:`reaction_outcome_matrix`.
    chosen : numpy.ndarray
        ``(N, L)`` from :func:`~prcontact.monitor.policy.least_cost_reactions`.

    Returns
    -------
    numpy.ndarray
        ``(N, L)`` int8.
    """
    code_of = np.argmax(outcomes, axis=2).astype(np.int8)  # (N, 4): one outcome per reaction
    rows = np.arange(len(chosen))[:, None]
    return np.where(chosen >= 0, code_of[rows, np.maximum(chosen, 0)], np.int8(3))
