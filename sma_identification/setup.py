from glob import glob

from setuptools import find_packages
from setuptools import setup

package_name = 'sma_identification'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # One parameter file per node (ros__parameters, every default): --params-file.
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
    ],
    # Its Python libraries (the ROS ones, rclpy and the messages, come with ROS: package.xml).
    install_requires=['sma_core', 'sma_ros'],
    zip_safe=True,
    author='SMA suite maintainers',
    author_email='maintainers@sma-suite.org',
    maintainer='SMA suite maintainers',
    maintainer_email='maintainers@sma-suite.org',
    keywords=['ROS'],
    classifiers=[
        'Intended Audience :: Developers',
        'License :: OSI Approved :: Apache Software License',
        'Programming Language :: Python',
        'Topic :: Software Development',
    ],
    description='Recorder and identification node of the SMA actuator.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            # (installed to lib/sma_identification/, run with ./sma run)
            'recorder = sma_identification.recorder_node:main',
            'fit = sma_identification.fit_client:main',
            'twin = sma_identification.twin_node:main',
        ],
    },
)
