"""The 1 kHz contact monitor: the robot-side stack, the classifiers and the reaction choice
as one fail-safe object, and the replay of recorded logs through it."""
