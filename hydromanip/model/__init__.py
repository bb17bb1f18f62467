"""The model layer: the robot description, the actuators TOML and the Arm."""
