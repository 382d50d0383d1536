from setuptools import find_packages, setup

package_name = "morpho_mavlink_bridge"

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
    description="PX4 offboard bridge over MAVLink (pymavlink) for the MorphoCopter.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "px4_bridge = morpho_mavlink_bridge.px4_bridge_node:main",
        ],
    },
)
