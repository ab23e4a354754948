"""ament_python package: gear_sim (simulation core, CLI and ROS 2 simulator node)."""
from setuptools import find_packages, setup

PACKAGE = 'gear_sim'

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
        'Virtual gearbox test rig: 19-dof spur-gear transmission model and simulator node.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'gear-sim = gear_sim.cli.main:main',
            'simulator = gear_sim.ros.simulator_node:main',
            'recorder = gear_sim.ros.recorder_node:main',
        ],
    },
)
