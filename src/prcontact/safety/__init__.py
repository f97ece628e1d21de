"""Dangerous and less dangerous reactions to misclassified contacts, and p_th sweeps.

Three functions have their module's name, so they are not this package's names:
:func:`prcontact.safety.sweep.sweep`, :func:`prcontact.safety.certify.certify` and
:func:`prcontact.safety.learning_curve.learning_curve`.
"""

from prcontact.lazy import lazy_namespace

# name -> the module that defines it (imported on first use: they need pandas)
_PUBLIC = {
    # the budgets and the definitions of danger
    "TARGET_EPS": "prcontact.safety.budgets",
    "BUDGETS": "prcontact.safety.budgets",
    "DEFINITIONS": "prcontact.safety.budgets",
    "ADMITTING_DEFINITIONS": "prcontact.safety.budgets",
    # which reactions are dangerous, and what they do to the person
    "Outcomes": "prcontact.safety.labels",
    "danger_tables": "prcontact.safety.labels",
    "judge": "prcontact.safety.labels",
    "true_choice": "prcontact.safety.labels",
    "relief_table": "prcontact.safety.relief",
    "outcome_table": "prcontact.safety.outcome",
    "release_table": "prcontact.safety.outcome",
    "release_summary": "prcontact.safety.outcome",
    # the decision-policy families
    "Family": "prcontact.safety.families",
    "FAMILIES": "prcontact.safety.families",
    "family": "prcontact.safety.families",
    # decision policies over tables, and their trade-off fronts
    "ConformalPolicy": "prcontact.safety.decision",
    "CrossFittedOutcomePolicy": "prcontact.safety.decision",
    "SequentialPolicy": "prcontact.safety.decision",
    "predict_action": "prcontact.safety.decision",
    "decision_outcomes": "prcontact.safety.decision",
    "outcome_rates": "prcontact.safety.decision",
    "policy_points": "prcontact.safety.fronts",
    "front": "prcontact.safety.fronts",
    "comparison": "prcontact.safety.fronts",
    "best_at": "prcontact.safety.fronts",
    "harm_table": "prcontact.safety.expected_harm",
    # the paper's sweep over p_th
    "decisions": "prcontact.safety.sweep",
    "agreement": "prcontact.safety.sweep",
    # operating points, their certification, one decision per contact
    "tuned_operating_points": "prcontact.safety.operating_points",
    "paper_ratios": "prcontact.safety.operating_points",
    "conformal_p_values": "prcontact.safety.certify",
    "certified_points": "prcontact.safety.certify",
    "contact_decisions": "prcontact.safety.per_contact",
    "oracle_summary": "prcontact.safety.per_contact",
    "monitor_thresholds": "prcontact.safety.per_contact",
    "monitor_prices": "prcontact.safety.per_contact",
    "monitor_outcome_prices": "prcontact.safety.per_contact",
    "configurations_needed": "prcontact.safety.learning_curve",
}
__all__ = [*_PUBLIC]
__getattr__, __dir__ = lazy_namespace(__name__, _PUBLIC)
