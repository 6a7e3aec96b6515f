"""Package data: the default robot description (default_robot.toml)."""
