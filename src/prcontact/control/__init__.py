"""The robot-side stack: impedance control, momentum observer, detection, reactions."""
