"""The robot-side stack: impedance control, momentum observer, detection, reactions."""

from prcontact.lazy import lazy_namespace

# name -> the module that defines it (imported on first use: the stack loads the kernels)
_PUBLIC = {
    # one tick in, one tick out
    "Measurement": "prcontact.control.interface",
    "StackOutput": "prcontact.control.interface",
    "Reason": "prcontact.control.interface",
    "RobotStack": "prcontact.control.stack",
    # its configuration
    "StackConfig": "prcontact.control.config",
    "ImpedanceConfig": "prcontact.control.config",
    "ObserverConfig": "prcontact.control.config",
    "KalmanObserverConfig": "prcontact.control.config",
    "SlidingModeObserverConfig": "prcontact.control.config",
    "ImuObserverConfig": "prcontact.control.config",
    "DetectionConfig": "prcontact.control.config",
    "MotionLimits": "prcontact.control.config",
    "ReactionConfig": "prcontact.control.config",
    "load_stack": "prcontact.control.config",
    # the reactions and where they go
    "REACTIONS": "prcontact.control.reactions",
    "Action": "prcontact.control.reactions",
    "Mode": "prcontact.control.reactions",
    "Reaction": "prcontact.control.reactions",
    "ReactionTarget": "prcontact.control.reactions",
    "reaction_for": "prcontact.control.reactions",
    "reaction_target": "prcontact.control.reactions",
    "feasible": "prcontact.control.reactions",
    "PointToPoint": "prcontact.control.trajectory",
}
__all__ = [*_PUBLIC]
__getattr__, __dir__ = lazy_namespace(__name__, _PUBLIC)
