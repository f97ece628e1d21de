"""The 1 kHz contact monitor: the robot-side stack, the classifiers and the reaction choice
as one fail-safe object, and the replay of recorded logs through it.

Replaying a stream through a monitor is :func:`prcontact.replay` (its module,
:mod:`prcontact.monitor.replay`, has its name, so it is not one of this package's names).
"""

from prcontact.lazy import lazy_namespace

# name -> the module that defines it (imported on first use)
_PUBLIC = {
    "ContactMonitor": "prcontact.monitor.monitor",
    "Decision": "prcontact.monitor.monitor",
    "MonitorReason": "prcontact.monitor.monitor",
    # its configuration
    "MonitorConfig": "prcontact.monitor.config",
    "DecisionConfig": "prcontact.monitor.config",
    "CheckConfig": "prcontact.monitor.config",
    "HarmTable": "prcontact.monitor.config",
    "load_monitor_config": "prcontact.monitor.config",
    "require_model_files": "prcontact.monitor.config",
    # the networks' model files
    "ExportedModel": "prcontact.monitor.networks",
    "ModelFileError": "prcontact.errors",
    "load_model": "prcontact.monitor.networks",
    # the decision policies
    "Policy": "prcontact.monitor.policy",
    "ThresholdPolicy": "prcontact.monitor.threshold_policy",
    "ExpectedHarmPolicy": "prcontact.monitor.expected_harm_policy",
    "OutcomePolicy": "prcontact.monitor.outcome_policy",
    # logs and ROS 2 bags in, decisions out
    "JointMapping": "prcontact.monitor.replay",
    "ReplayError": "prcontact.errors",
    "DecisionLog": "prcontact.monitor.replay",
    "measurements": "prcontact.monitor.replay",
    "parquet_measurements": "prcontact.monitor.replay",
    "mcap_measurements": "prcontact.monitor.replay",
    "read_decisions": "prcontact.monitor.replay",
    "same_decisions": "prcontact.monitor.replay",
    # live on a robot's ROS 2 topics over DDS (the live extra)
    "LiveMonitor": "prcontact.monitor.live",
    "Watchdog": "prcontact.monitor.live",
    "SessionRecorder": "prcontact.monitor.live",
}
__all__ = [*_PUBLIC]
__getattr__, __dir__ = lazy_namespace(__name__, _PUBLIC)
