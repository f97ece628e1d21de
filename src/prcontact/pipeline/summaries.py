"""The text summaries the commands print: one formatter per summary, for ``prcontact
evaluate``, ``prcontact compare`` and ``prcontact reproduce`` alike."""

from __future__ import annotations

from collections.abc import Mapping


def accuracy_lines(accuracy: Mapping[str, Mapping], label: str = "held out") -> list[str]:
    """The classifiers' accuracy, one line per network.

    Parameters
    ----------
    accuracy : mapping of str to mapping
        The evaluation summary's ``accuracy``: per network, its ``clamping``,
        ``collision`` and ``balanced`` accuracy and its number of ``samples``.
    label : str
        How the figures were obtained: ``held out`` (left out of the training) or
        ``scored`` (given models scored on the data).

    Returns
    -------
    list of str
        One line per network.
    """
    return [
        f"{label} {name:12s} clamping {acc['clamping']:.1%} collision "
        f"{acc['collision']:.1%} (balanced {acc['balanced']:.1%}), {acc['samples']} samples"
        for name, acc in accuracy.items()
    ]


def ladder_lines(ladder) -> list[str]:
    """What each ingredient of the decision policy buys, one line per rung of the ladder.

    Parameters
    ----------
    ladder : pandas.DataFrame or None
        The comparison's ladder (:func:`prcontact.safety.ladder.summarise_held_out`).

    Returns
    -------
    list of str
        A heading and one line per rung; nothing without a ladder.
    """
    if ladder is None or ladder.empty:
        return []
    return [
        "--- what each ingredient buys: worst configuration, R_danger <= 0.5 % ---",
        *(
            f"{row['definition']:9s} {row['adds']:34s} R_opt {row['hindsight_R_opt']:.1%} "
            f"(kept {row['hindsight_R_kept']:.1%}) in hindsight; tuned: R_opt "
            f"{row['tuned_R_opt']:.1%}, R_danger {row['tuned_R_danger']:.2%} (a perfect "
            f"classifier: {row['oracle_R_danger']:.2%})"
            for row in ladder.to_dict("records")
        ),
    ]
