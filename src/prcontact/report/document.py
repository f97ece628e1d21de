"""The evaluation report: one Markdown file and one self-contained HTML file.

:func:`write_report` reads an evaluation directory (see :mod:`prcontact.pipeline.evaluation`),
draws its figures (:mod:`prcontact.report.evaluation_figures`) and writes::

    OUT/report.md        text and tables; figures linked from OUT/figures/
    OUT/report.html      the same, figures embedded as PNG data URIs (no external files),
                         and the event browser (:mod:`prcontact.report.event_browser`)
    OUT/events.csv       the browser's table of events
    OUT/figures/*.png    each figure as PNG and SVG
    OUT/figures/*.svg

Percentages carry one decimal; intervals are 95 % bootstrap intervals over events.
"""

from __future__ import annotations

from pathlib import Path

from prcontact.io import write_text, write_with
from prcontact.report.ablation_section import _ablation
from prcontact.report.blocks import _Block, _html, _markdown
from prcontact.report.curve_section import _learning_curve
from prcontact.report.dataset_sections import _events
from prcontact.report.evaluation_figures import (
    DEFINITION_FIGURES,
    load_evaluation,
    save_evaluation_figures,
)
from prcontact.report.event_browser import browser_data, browser_html
from prcontact.report.outcome_section import _people
from prcontact.report.paper_sections import (
    _accuracy,
    _agreement,
    _comparison,
    _inputs,
    _rates,
    _searches,
    _wrong_chain,
)
from prcontact.report.policy_sections import _policies
from prcontact.report.real_robot_section import real_robot_blocks
from prcontact.robot.parameters import RobotParameters
from prcontact.safety.budgets import REPORTED_DEFINITIONS


def write_report(
    evaluation_dir: str | Path,
    out_dir: str | Path,
    dataset_dir: str | Path | None = None,
    compare_dir: str | Path | None = None,
    robot: RobotParameters | None = None,
    closed_loop_dir: str | Path | None = None,
    real_robot_dir: str | Path | None = None,
) -> dict[str, Path]:
    """Write the evaluation report (Markdown and self-contained HTML) and its figures.

    Parameters
    ----------
    evaluation_dir : str or Path
        Output directory of :func:`prcontact.pipeline.evaluation.evaluate`.
    out_dir : str or Path
        Where ``report.md``, ``report.html`` and ``figures/`` go.
    dataset_dir : str or Path, optional
        The dataset the evaluation ran on; if given, the report lists its events per
        configuration and case.
    compare_dir : str or Path, optional
        Output of ``prcontact compare``; if given, the report compares the decision
        policies beyond the paper's, and the event browser each contact's decision.
    robot : RobotParameters, optional
        The robot the dataset was recorded on (its plant set); with ``dataset_dir``, the
        page gets the event browser, which draws it.
    closed_loop_dir : str or Path, optional
        A closed-loop test campaign (``prcontact simulate --monitor``); if given, the
        report opens with what happened to its people.
    real_robot_dir : str or Path, optional
        The real robot's protocols replayed (:func:`prcontact.pipeline.real_robot.real_robot`);
        if given, the report holds their figures beside the published ones.

    Returns
    -------
    dict of str to Path
        Every written file by its path relative to ``out_dir`` (``report.md``,
        ``report.html``, ``events.csv``, ``figures/fig4_fca_geometric.png``, ...).
    """
    out = Path(out_dir)
    ev = load_evaluation(evaluation_dir)
    figure_dir = out / "figures"
    figures: dict[str, list[Path]] = {}
    available = [d for d in REPORTED_DEFINITIONS if d in set(ev.sweep["definition"])]
    for i, definition in enumerate(available):
        figures.update(
            save_evaluation_figures(
                ev,
                figure_dir,
                definition=definition,
                figures=None if i == 0 else DEFINITION_FIGURES,
                suffix=f"_{definition}",
            )
        )
    title = "Contact classification with a safe fallback: this run against the paper"
    blocks = [
        _Block("h1", title),
        _Block(
            "p",
            "Reproduction of 'Quantifying Uncertainties of Contact Classifications in a "
            "Human-Robot Collaboration with Parallel Robots' on simulated data, evaluated "
            "on held-out spatial blocks of configurations. Below the first section, "
            "percentages are shares "
            "of classified samples (1 ms each, after detection) unless a table says "
            "contacts.",
        ),
    ]
    if closed_loop_dir is not None or compare_dir is not None:
        blocks += _people(
            None if closed_loop_dir is None else Path(closed_loop_dir),
            None if compare_dir is None else Path(compare_dir),
            figure_dir,
        )
    blocks += _inputs(ev)
    blocks += real_robot_blocks(None if real_robot_dir is None else Path(real_robot_dir))
    if dataset_dir is not None:
        blocks += _events(dataset_dir)
    blocks += _accuracy(ev, figures)
    blocks += _searches(ev)
    blocks += _comparison(ev, figures)
    blocks += _wrong_chain(ev)
    blocks += _rates(ev, figures)
    blocks += _agreement(ev)
    blocks += _learning_curve(Path(evaluation_dir), ev.summary, figure_dir)
    blocks += _ablation(ev.summary)
    if compare_dir is not None:
        blocks += _policies(Path(compare_dir), figure_dir)
    written: dict[str, Path] = {}
    if dataset_dir is not None and robot is not None:
        browser = browser_data(dataset_dir, robot, evaluation_dir, compare_dir)
        written["events.csv"] = write_with(
            out / "events.csv", lambda tmp: browser.table.to_csv(tmp, index=False)
        )
        blocks += [
            _Block("h2", "Event browser"),
            _Block(
                "p",
                f"All {len(browser.table)} contacts of the dataset are listed in `events.csv`; "
                "the HTML page browses them.",
            ),
            _Block("html", browser_html(browser.payload)),
        ]
    written["report.md"] = write_text(out / "report.md", _markdown(blocks, out))
    written["report.html"] = write_text(out / "report.html", _html(blocks, title))
    for paths in figures.values():
        for path in paths:
            written[path.relative_to(out).as_posix()] = path
    return written
