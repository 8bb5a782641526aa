"""Packaging of sma_core, the suite's ROS-free library.

Built by colcon as an ament_python package (./sma setup), and also
pip-installable on its own: ``pip install ./src/sma_core``.

The package root is the module's own directory (``package_dir``: ``sma_core``
is ``.``), so ``src/`` holds the two colcon packages side by side, ``sma_core``
and ``sma_ros``, and colcon finds both (it does not look inside a package).
setuptools leaves this setup script out of the modules it installs.
"""

from glob import glob

from setuptools import find_packages, setup

package_name = "sma_core"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name] + [f"{package_name}.{p}" for p in find_packages(".")],
    package_dir={package_name: "."},
    package_data={package_name: ["rigs/*.yaml", "daq/maps/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages",
            ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # The shipped rigs and channel maps, where ROS tools look (found by name from
        # Python through the package itself: sma_core.rig.load_rig, daq.channels).
        ("share/" + package_name + "/config/rigs", sorted(glob("rigs/*.yaml"))),
        ("share/" + package_name + "/config/maps", sorted(glob("daq/maps/*.yaml"))),
    ],
    python_requires=">=3.10",
    # Every library the core imports (their rosdep keys: package.xml); pinned versions:
    # requirements/python.txt.
    install_requires=["numpy", "scipy", "numba", "pyyaml", "ruamel.yaml", "matplotlib",
                      "pymodbus", "pyserial", "rosbags", "mcap", "tqdm", "pysindy",
                      "distributed"],
    zip_safe=False,
    author="SMA suite maintainers",
    author_email="maintainers@sma-suite.org",
    maintainer="SMA suite maintainers",
    maintainer_email="maintainers@sma-suite.org",
    keywords=["shape memory alloy", "actuator", "system identification", "control"],
    classifiers=[
        "Intended Audience :: Science/Research",
        "License :: OSI Approved :: Apache Software License",
        "Programming Language :: Python :: 3",
        "Topic :: Scientific/Engineering",
    ],
    description="ROS-free core library of the SMA rotary actuator suite.",
    license="Apache-2.0",
    tests_require=["pytest", "hypothesis"],
    # Installed to <prefix>/bin (no script_dir in setup.cfg): on PATH once the
    # workspace is sourced, e.g. after eval "$(./sma env)".
    entry_points={
        "console_scripts": [
            "sma-identify = sma_core.cli.identify:main",
            "sma-experiment = sma_core.cli.experiment:main",
            "sma-calibrate = sma_core.daq.calibrate:main",
            "sma-hil-bench = sma_core.daq.hil_bench:main",
        ],
    },
)
