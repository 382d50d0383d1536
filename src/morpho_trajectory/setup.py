from setuptools import find_packages, setup

package_name = "morpho_trajectory"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="MorphoCopter maintainers",
    maintainer_email="maintainers@morphocopter.invalid",
    description="Minimum-snap/jerk trajectories with a fold schedule, mission files and a narrow-gap planner for the MorphoCopter.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "trajectory_generator = morpho_trajectory.trajectory_generator_node:main",
        ],
    },
)
