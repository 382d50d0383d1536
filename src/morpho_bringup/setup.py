from setuptools import find_packages, setup

package_name = "morpho_bringup"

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
    description="The `morpho` CLI and the node-graph runner for the MorphoCopter stack.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "morpho = morpho_bringup.cli:main",
            "visualizer = morpho_bringup.visualizer_node:main",
        ],
    },
)
