from setuptools import find_packages, setup

package_name = "morpho_control"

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
    description="State estimator, position controller and alpha-aware attitude controller for the MorphoCopter.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "state_estimator = morpho_control.state_estimator_node:main",
            "position_controller = morpho_control.position_controller_node:main",
            "attitude_controller = morpho_control.attitude_controller_node:main",
        ],
    },
)
