"""loaders: MCAP logs, ROS 2 bags and RL rollouts in; frames out."""
