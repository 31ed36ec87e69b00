"""ament_python package definition for tether_planner."""

from glob import glob

from setuptools import find_packages, setup

package_name = "tether_planner"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["numpy", "scipy", "numba"],
    # `tether-plan sweep` / `pareto` (tether_planner/sweep/); the Makefile installs them.
    extras_require={
        "sweep": ["dask", "distributed", "pyarrow", "threadpoolctl", "pyyaml", "matplotlib"]
    },
    zip_safe=True,
    maintainer="tether_planner maintainers",
    maintainer_email="maintainer@example.com",
    description=(
        "ROS 2 planning service computing optimal tether-lofting trajectories and driving a winch"
    ),
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "tether-plan = tether_planner.cli:main",
            "planner_node = tether_planner.nodes.planner_node:main",
            "winch_sim_node = tether_planner.nodes.winch_sim_node:main",
            "tether-demo = tether_planner.nodes.demo:main",
        ],
    },
)
