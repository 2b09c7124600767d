"""Real-drive torque sinks, their safety guard and emulated drives (no ROS)."""
