"""ament_python build description of gear_whine_ros (colcon and pip both use it)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "gear_whine_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", [f for f in glob("config/*") if "." in f]),
        (f"share/{PACKAGE}/config/can", glob("config/can/*")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    package_data={PACKAGE: ["py.typed"]},
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="gear_whine_ros maintainers",
    maintainer_email="maintainers@users.noreply.github.com",
    description="Emulated drivetrain test rig for active gear-whine control (ROS 2).",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "gear-whine = gear_whine_ros.cli.main:main",
            "plant_node = gear_whine_ros.plant_node:main",
            "pid_node = gear_whine_ros.pid_node:main",
            "fxlms_node = gear_whine_ros.fxlms_node:main",
            "recorder_node = gear_whine_ros.recorder_node:main",
            "replay_node = gear_whine_ros.replay_node:main",
            "foxglove_node = gear_whine_ros.foxglove_node:main",
            "rig_container = gear_whine_ros.rig_container:main",
        ],
    },
)
