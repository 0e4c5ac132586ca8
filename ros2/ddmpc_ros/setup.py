"""ament_python wrapper so that `ros2 run ddmpc_ros controller` works in a colcon workspace.

ddmpc itself is a plain Python package: install it into the Python that ROS 2 uses
(`pip install -e <repo>`), then build this package with colcon."""

from glob import glob

from setuptools import setup

setup(
    name="ddmpc_ros",
    version="0.1.0",
    packages=["ddmpc_ros"],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/ddmpc_ros"]),
        ("share/ddmpc_ros", ["package.xml"]),
        ("share/ddmpc_ros/params", glob("../../src/ddmpc/adapters/ros2/params/*.yaml")),
        ("share/ddmpc_ros/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    entry_points={"console_scripts": ["controller = ddmpc_ros.controller:main", "sim = ddmpc_ros.sim:main",
                                    "controller_server = ddmpc_ros.controller_server:main"]},
)
