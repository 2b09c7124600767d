"""gear_whine_ros: an emulated drivetrain test rig for active gear-whine control.

Layers, each importing only those before it (tests/test_layering.py holds the order):
core, contract, physics, control, bag, drive, rig, offline, graph, studies (ROS-free),
then ros, the nodes and cli.
"""

__version__ = "0.1.0"
