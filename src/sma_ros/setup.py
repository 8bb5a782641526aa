"""Packaging of sma_ros, the suite's ROS-side helper library (an ament_python package).

As ``sma_core`` beside it, the package root is the module's own directory
(``package_dir``: ``sma_ros`` is ``.``); setuptools leaves this script out.
"""

from setuptools import setup

package_name = 'sma_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    package_dir={package_name: '.'},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    # Its Python libraries (the ROS ones, rclpy and the messages, come with ROS: package.xml).
    install_requires=['sma_core', 'pyyaml'],
    zip_safe=True,
    author='SMA suite maintainers',
    author_email='maintainers@sma-suite.org',
    maintainer='SMA suite maintainers',
    maintainer_email='maintainers@sma-suite.org',
    keywords=['ROS'],
    description='ROS-side helper library of the SMA actuator suite.',
    license='Apache-2.0',
    tests_require=['pytest'],
)
