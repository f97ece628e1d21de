"""The pipeline: the jobs that turn configurations into result folders (the robot at home,
scenarios, training and evaluation, the policy comparison, the whole reproduction), as
functions the CLI calls.

The policy comparison and the reproduction are :func:`prcontact.compare` and
:func:`prcontact.reproduce`, and the real robot's experiments replayed on the bench
:func:`prcontact.pipeline.real_robot.real_robot`: each has its module's name, so it is
not this package's name.
"""

from prcontact.lazy import lazy_namespace

# name -> the module that defines it (imported on first use)
_PUBLIC = {
    "home_pose": "prcontact.pipeline.home",
    "simulate_and_write": "prcontact.pipeline.scenarios",
    "monitor_runs": "prcontact.pipeline.scenarios",
    "simulate_campaign": "prcontact.pipeline.campaign",
    "replay_log": "prcontact.pipeline.replay",
    "train": "prcontact.pipeline.evaluation",
    "evaluate": "prcontact.pipeline.evaluation",
    "apply_models": "prcontact.pipeline.evaluation",
    "animate_log": "prcontact.pipeline.animation",
    "animate_event": "prcontact.pipeline.animation",
    "animate_event_branches": "prcontact.pipeline.animation",
}
__all__ = [*_PUBLIC]
__getattr__, __dir__ = lazy_namespace(__name__, _PUBLIC)
