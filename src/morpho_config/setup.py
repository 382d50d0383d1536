import os
from glob import glob

from setuptools import find_packages, setup

package_name = "morpho_config"

# `config` here is a symlink to the workspace's top-level config/ tree (the one source of
# truth, which the docs and tests name as config/...). Every file under it is installed into
# share/morpho_config/config with its relative layout. The glob is relative to the working
# directory, which is this package's directory for `colcon build` and `pip install -e`, and
# the package's build directory (holding a symlink of each of these files) for
# `colcon build --symlink-install`.
config_files = sorted(p for p in glob("config/**/*", recursive=True) if os.path.isfile(p))
if not any(p.endswith(os.path.join("vehicles", "morphocopter_4_2.yaml")) for p in config_files):
    raise RuntimeError(f"morpho_config: no config tree under {os.path.abspath('config')}")
data_files = {}
for path in config_files:
    data_files.setdefault(os.path.join("share", package_name, os.path.dirname(path)), []).append(path)

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ] + sorted(data_files.items()),
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="MorphoCopter maintainers",
    maintainer_email="maintainers@morphocopter.invalid",
    description="The MorphoCopter stack's shipped configuration and the lookup that finds it.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
        ],
    },
)
