"""The nodes' logic without ROS: the block transport and its layouts, the plant's
command gate and real-time pacing, the plant's options, health reports, the replay
plan and the Foxglove bridge. The nodes at the package's top level wire these to
rclpy; tests run them without it."""
