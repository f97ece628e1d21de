"""Figures and reports."""

from prcontact.lazy import lazy_namespace

# name -> the module that defines it (imported on first use: they need matplotlib)
_PUBLIC = {
    "write_report": "prcontact.report.document",
    "draw_robot": "prcontact.report.robot_figure",
    "save_robot_figure": "prcontact.report.robot_figure",
    "save_scenario_figure": "prcontact.report.scenario_figure",
    "save_decision_figure": "prcontact.report.monitor_figure",
    "save_summary_figure": "prcontact.report.dataset_figures",
    "load_evaluation": "prcontact.report.evaluation_figures",
    "save_evaluation_figures": "prcontact.report.evaluation_figures",
    "BodyPart": "prcontact.report.animation",
    "animate": "prcontact.report.animation",
    "animate_branches": "prcontact.report.animation",
    "browser_data": "prcontact.report.event_browser",
    "browser_html": "prcontact.report.event_browser",
}
__all__ = [*_PUBLIC]
__getattr__, __dir__ = lazy_namespace(__name__, _PUBLIC)
