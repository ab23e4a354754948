"""ament_python package: gear_rig (the rig contract both sides import, and the bringup)."""
from setuptools import find_packages, setup

PACKAGE = 'gear_rig'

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
        'Virtual gearbox rig: the rig contract (topics, channels, units, QoS, stamps, typestore, '
        'ground truth) shared by gear_sim and gear_analysis, and the bringup (gear-rig, launch).'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'gear-rig = gear_rig.launcher:main',
        ],
    },
)
