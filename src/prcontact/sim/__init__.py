"""The simulated test bench: MuJoCo plant, sensors, human body parts, scenarios."""
