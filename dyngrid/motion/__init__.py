"""Motion models: the odometry motion model of Probabilistic Robotics (Table 5.6)."""
