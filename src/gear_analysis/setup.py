"""ament_python package: gear_analysis (condition-monitoring core, CLI and ROS 2 analysis node)."""
from setuptools import find_packages, setup

PACKAGE = 'gear_analysis'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='gear rig developers',
    maintainer_email='gear-rig@example.com',
    description=(
        'Condition monitoring for the virtual gearbox rig: TSA, demodulation, metrics, classifier.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'gear-analysis = gear_analysis.cli:main',
            'analyzer = gear_analysis.ros.analyzer_node:main',
        ],
    },
)
