from setuptools import find_packages, setup

package_name = "morpho_sim"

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
    description="MorphoCopter dynamics, a PX4 stand-in speaking MAVLink and a motion-capture emulator.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim = morpho_sim.sim_node:main",
        ],
    },
)
