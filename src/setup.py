"""Packaging of sma_core, the suite's ROS-free library.

Built by colcon as an ament_python package (./sma setup), and also
pip-installable on its own: ``pip install ./src``.
"""

from setuptools import find_packages
from setuptools import setup

package_name = 'sma_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['sma_core', 'sma_core.*']),
    package_data={'sma_core': ['*.yaml', '**/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    python_requires='>=3.10',
    install_requires=['setuptools', 'numpy', 'scipy', 'numba', 'pyyaml', 'matplotlib', 'pysindy'],
    zip_safe=False,
    author='SMA suite maintainers',
    author_email='maintainers@sma-suite.org',
    maintainer='SMA suite maintainers',
    maintainer_email='maintainers@sma-suite.org',
    keywords=['shape memory alloy', 'actuator', 'system identification', 'control'],
    classifiers=[
        'Intended Audience :: Science/Research',
        'License :: OSI Approved :: Apache Software License',
        'Programming Language :: Python :: 3',
        'Topic :: Scientific/Engineering',
    ],
    description='ROS-free core library of the SMA rotary actuator suite.',
    license='Apache-2.0',
    tests_require=['pytest', 'hypothesis'],
    # Installed to <prefix>/bin (no script_dir in setup.cfg): on PATH once the
    # workspace is sourced, e.g. after eval "$(./sma env)".
    entry_points={
        'console_scripts': [
            'sma-identify = sma_core.cli.identify:main',
            'sma-experiment = sma_core.cli.experiment:main',
            'sma-calibrate = sma_core.daq.calibrate:main',
            'sma-hil-bench = sma_core.daq.hil_bench:main',
        ],
    },
)
