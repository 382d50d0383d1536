import os
from glob import glob

from setuptools import find_packages, setup

package_name = "morpho_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ] + [
        # The workspace-level config/ tree is installed into this package's share directory
        # so that `ros2 run` in a colcon install finds vehicles, params, missions and worlds.
        (os.path.join("share", package_name, os.path.dirname(os.path.relpath(path, "../.."))), [path])
        for path in glob("../../config/**/*.yaml", recursive=True) + glob("../../config/**/*.xml", recursive=True)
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
        ],
    },
)
