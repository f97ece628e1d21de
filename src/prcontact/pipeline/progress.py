"""Progress of a long stage (training, evaluation, comparison) on the terminal, as the
campaign shows its runs: steps done, their rate and the time left."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from tqdm import tqdm


@contextmanager
def steps(name: str, total: int | None, enabled: bool = True) -> Iterator[Callable]:
    """A progress bar over the steps of a stage.

    Parameters
    ----------
    name : str
        The stage, the bar's label.
    total : int or None
        Steps expected (None: not known yet; ``step`` may set it).
    enabled : bool
        Show the bar (False: ``step`` does nothing visible).

    Yields
    ------
    callable
        ``step(what, total=None)``: one step done, ``what`` the step that follows or
        ended; ``total`` corrects the number of steps expected.
    """
    bar = tqdm(total=total, desc=name, unit="step", disable=not enabled)

    def step(what: str, total: int | None = None) -> None:
        if total is not None:
            bar.total = total
        bar.set_postfix_str(what, refresh=False)
        bar.update(1)

    try:
        yield step
    finally:
        bar.close()
