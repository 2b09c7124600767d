"""The node graph without ROS: its plan (nodes, parameter files, processes) and the
launcher that runs it as processes (`gear-whine rig`)."""
