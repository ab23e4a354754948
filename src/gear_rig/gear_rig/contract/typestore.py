"""The rosbags typestore of rig bags: ROS 2 Jazzy plus the gear_msgs types.

Both the bag writers (gear_sim) and the readers (gear_analysis) use this one store, built from the
``.msg`` files themselves (installed share folder of gear_msgs, else the source tree), so a bag
always carries the definitions it was written with and reads without a compiled gear_msgs.
"""
from __future__ import annotations

import functools
from pathlib import Path

#: every message type of gear_msgs (file stems of ``src/gear_msgs/msg``)
GEAR_MSGS_TYPES = ('GearFault', 'GroundTruth', 'SignalBlock', 'GearDiagnosis', 'Diagnosis',
                   'TachPulses')


def gear_msgs_dir() -> Path:
    """Folder holding the gear_msgs ``.msg`` files (installed share dir, else the source tree)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory('gear_msgs')) / 'msg'
        if installed.is_dir() and all((installed / f'{n}.msg').is_file()
                                      for n in GEAR_MSGS_TYPES):
            return installed
    except (ImportError, LookupError, OSError, ValueError):
        pass
    here = Path(__file__).resolve()
    for parent in here.parents:
        cand = parent / 'gear_msgs' / 'msg'
        if cand.is_dir():
            return cand
    raise FileNotFoundError('gear_msgs .msg files not found (neither installed nor in src/)')


@functools.lru_cache(maxsize=1)
def rig_typestore():
    """ROS 2 Jazzy typestore of rosbags with every gear_msgs type registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    folder = gear_msgs_dir()
    types: dict = {}
    for name in GEAR_MSGS_TYPES:
        text = (folder / f'{name}.msg').read_text(encoding='utf-8')
        types.update(get_types_from_msg(text, f'gear_msgs/msg/{name}'))
    store.register(types)
    return store
