"""The pipeline: the jobs that turn configurations into result folders (the robot at home,
scenarios, training and evaluation, the policy comparison, the whole reproduction), as
functions the CLI calls."""
