"""ament_python package: gear_rig (the rig contract both sides import, and the bringup).

The rig's configuration files (``config/``, a link to the repository's ``config/`` folder) and
the launch files are installed into ``share/gear_rig``, where the nodes look for a relative
``config_file`` when it is not found from the working directory (``ros2 run`` / ``ros2 launch``
from anywhere). For an editable install, ``scripts/link_data_files.py src/gear_rig`` links them.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'gear_rig'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.*'))),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + PACKAGE + '/config/scenarios', sorted(glob('config/scenarios/*.yaml'))),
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
