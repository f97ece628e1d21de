"""The budgets the safety figures are held to, and the definitions of danger: one place.

- :data:`TARGET_EPS`: the project's budget, 0.5 % (the seed paper's dangerous reactions
  in at most 0.5 % of the samples; the monitor's contacts harmed beyond a perfect
  classifier's in any held-out configuration);
- :data:`BUDGETS`: the budgets the trade-off fronts are read at;
- :data:`DEFINITIONS`: the definitions of a dangerous reaction (:mod:`prcontact.safety.labels`),
  and :data:`REPORTED_DEFINITIONS` with the other opening variant's tables beside them;
- :data:`ADMITTING_DEFINITIONS`: those a monitor's settings are admitted by.
"""

from __future__ import annotations

# the project's budget on dangerous reactions (R_danger) and harmed contacts
TARGET_EPS = 0.005
# the budgets on R_danger the comparison reports, the target among them
BUDGETS = (0.01, TARGET_EPS, 0.001)
# the definitions of danger (safety.labels): the seed paper's rule on the robot's own
# targets, the paper's simulated labels, those of them the misclassification caused
# (against the right reaction), and harm against zero-g (beyond the paper)
DEFINITIONS = ("geometric", "simulated", "relative", "harm")
# the monitor's settings are admitted by the paper's rule, by the simulated labels the
# misclassification caused and by harm. The literal simulated label is reported, not
# admitting: at high speed it counts the braking every reaction shares, the right one too
# (docs/safety.md, the definitions of danger)
ADMITTING_DEFINITIONS = ("geometric", "relative", "harm")
# the opening variant a campaign branches beside the stack's (its tables' suffix)
OTHER_OPENING_VARIANT = "platform_rotation"
# the tables an evaluation writes: the stack's opening variant, then the other one
REPORTED_DEFINITIONS = (*DEFINITIONS, *(f"{d}_{OTHER_OPENING_VARIANT}" for d in DEFINITIONS))
