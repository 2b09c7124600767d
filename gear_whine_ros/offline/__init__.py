"""The rig without ROS: the offline runner (`gear-whine simulate`), its closed loops
per sample and per block, and the secondary-path identification. Same physics, same
bag as the node graph."""
