"""The simulated test bench: MuJoCo plant, sensors, human body parts, scenarios."""

from prcontact.lazy import lazy_namespace

# name -> the module that defines it (imported on first use: they need MuJoCo or pandas)
_PUBLIC = {
    # the bench's configuration
    "BenchConfig": "prcontact.sim.config",
    "EncoderConfig": "prcontact.sim.config",
    "DriveConfig": "prcontact.sim.config",
    "FrictionConfig": "prcontact.sim.config",
    "BodyPartSpec": "prcontact.sim.config",
    "BodyPartTable": "prcontact.sim.config",
    "ImuConfig": "prcontact.sim.config",
    "RandomizationConfig": "prcontact.sim.config",
    "ContactConfig": "prcontact.sim.config",
    "GeometryConfig": "prcontact.sim.config",
    "WatchdogConfig": "prcontact.sim.config",
    "load_bench": "prcontact.sim.config",
    # the plant and the human body parts
    "Plant": "prcontact.sim.plant",
    "PlantError": "prcontact.errors",
    "HumanBody": "prcontact.sim.mjcf",
    "build_model": "prcontact.sim.mjcf",
    "robot_geoms": "prcontact.sim.mjcf",
    # one scenario in closed loop
    "Scenario": "prcontact.sim.scenario",
    "ContactSpec": "prcontact.sim.scenario",
    "ReactionSpec": "prcontact.sim.scenario",
    "ScenarioError": "prcontact.errors",
    "load_scenario": "prcontact.sim.scenario",
    "ClosedLoop": "prcontact.sim.bench",
    "ScenarioLog": "prcontact.sim.recording",
    "run_scenario": "prcontact.sim.bench",
    "react_on_detection": "prcontact.sim.bench",
    "policy_for": "prcontact.sim.bench",
    "summarize": "prcontact.sim.recording",
    # the bench as a robot on the network (the live extra)
    "BenchServer": "prcontact.sim.serve",
    "ServeResult": "prcontact.sim.serve",
    # campaigns: their catalogue of runs, each run into one contact event
    "CampaignConfig": "prcontact.sim.campaign",
    "Configuration": "prcontact.sim.campaign",
    "Ranges": "prcontact.sim.campaign",
    "Recording": "prcontact.sim.campaign",
    "Counterfactuals": "prcontact.sim.campaign",
    "Run": "prcontact.sim.campaign",
    "load_campaign": "prcontact.sim.campaign",
    "catalogue": "prcontact.sim.campaign",
    "make_run": "prcontact.sim.campaign",
    "Workspace": "prcontact.sim.workspace",
    "draw_configurations": "prcontact.sim.workspace",
    "EventResult": "prcontact.sim.episode",
    "run_event": "prcontact.sim.episode",
    "CampaignInputs": "prcontact.sim.runner",
    "MonitorSpec": "prcontact.sim.runner",
    "load_inputs": "prcontact.sim.runner",
    "load_monitor": "prcontact.sim.runner",
    "run_campaign": "prcontact.sim.runner",
    "code_fingerprint": "prcontact.sim.runner",
}
__all__ = [*_PUBLIC]
__getattr__, __dir__ = lazy_namespace(__name__, _PUBLIC)
