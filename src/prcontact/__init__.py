"""prcontact: safe physical human-robot collaboration with parallel robots.

The names a user calls are here, each loaded on first use (so that ``import prcontact``
stays as light as the robot side)::

    import prcontact

    sets = prcontact.load_robot_sets("configs/imes_3rrr.toml")
    bench = prcontact.load_bench("configs/bench.toml")
    scenario, _ = prcontact.load_scenario("configs/scenarios/clamping_chain1.toml")
    log = prcontact.run_scenario(scenario, sets["model"], sets["plant"], bench)

Subpackages, by layer from the robot side up
--------------------------------------------
robot
    Parameters, kinematics and operational-space dynamics of a planar 3-RRR.
control
    The robot-side stack: impedance control, momentum observer, detection, reactions.
monitor
    The 1 kHz contact monitor and the replay of recorded logs through it.
data
    The contact dataset: schema, campaign storage, validated loading.
sim
    The MuJoCo bench: plant, sensors, human body parts, scenarios, campaigns.
learn
    Features, the paper's classifiers, grouped grid search, model files.
safety
    Danger, harm and the person's outcome; decision policies and their tuning.
report
    Figures and reports.
pipeline
    The jobs that turn configurations into result folders (what the CLI runs).

Each subpackage's ``__all__`` lists its own public names, loaded on first use in the same
way; the rest of a subpackage is reached through its modules.
"""

from importlib.metadata import PackageNotFoundError, version

from prcontact.lazy import lazy_namespace

try:
    __version__ = version("prcontact")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

# name -> the module that defines it
_PUBLIC = {
    # the robot and its stack
    "RobotModel": "prcontact.robot.model",
    "RobotParameters": "prcontact.robot.parameters",
    "load_robot": "prcontact.robot.config",
    "load_robot_sets": "prcontact.robot.config",
    "RobotStack": "prcontact.control.stack",
    "load_stack": "prcontact.control.config",
    "Measurement": "prcontact.control.interface",
    # the contact monitor, and replaying a log or a ROS 2 bag through it
    "ContactMonitor": "prcontact.monitor.monitor",
    "Decision": "prcontact.monitor.monitor",
    "MonitorConfig": "prcontact.monitor.config",
    "load_monitor_config": "prcontact.monitor.config",
    "JointMapping": "prcontact.monitor.replay",
    "measurements": "prcontact.monitor.replay",
    "replay": "prcontact.monitor.replay",
    # the bench: scenarios in closed loop, campaigns and their dataset
    "load_bench": "prcontact.sim.config",
    "Scenario": "prcontact.sim.scenario",
    "load_scenario": "prcontact.sim.scenario",
    "ClosedLoop": "prcontact.sim.bench",
    "run_scenario": "prcontact.sim.bench",
    "load_campaign": "prcontact.sim.campaign",
    "load_monitor": "prcontact.sim.runner",
    "run_campaign": "prcontact.sim.runner",
    "load_dataset": "prcontact.data.store",
    # training, evaluating, tuning the monitor, the whole job
    "TrainingConfig": "prcontact.learn.config",
    "train": "prcontact.pipeline.evaluation",
    "evaluate": "prcontact.pipeline.evaluation",
    "compare": "prcontact.pipeline.compare",
    "reproduce": "prcontact.pipeline.reproduce",
    "PrcontactError": "prcontact.errors",
}
__all__ = ["__version__", *_PUBLIC]
__getattr__, __dir__ = lazy_namespace(__name__, _PUBLIC)
