from glob import glob

from setuptools import find_packages, setup

package_name = "paci_watchdog"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench", "bench.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    # numba: the narrow phase compiled (re-check 3-10x faster; without it the numpy original runs)
    install_requires=["setuptools", "numpy", "pyyaml", "numba"],
    extras_require={
        "pypi": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces", "pin", "example-robot-data-loaders",
                 "rosbags", "matplotlib"],
        "test": ["pytest", "pytest-xdist", "import-linter", "hypothesis", "ruff", "mypy", "types-PyYAML"],
    },
    zip_safe=True,
    maintainer="paci_watchdog developers",
    maintainer_email="paci-watchdog@example.com",
    description="Predictive collision watchdog: Coons-patch robot sweeps against growing obstacle sweeps.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "paci-watchdog = paci_watchdog.tools.cli:main",
            "paci_watchdog = paci_watchdog.ros.entry:main",
        ],
    },
)
