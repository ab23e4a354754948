"""Small rig bags for the bad-input tests: synthetic signals written like the rig writes them.

Not a test module (no ``test_`` prefix): helpers shared by ``test_badinput_bags.py`` and
``test_fuzz_bags.py``. The bags are written with :func:`gear_sim.io.bag_writer.open_mcap_writer`
(the writer of ``gear-sim simulate`` and of the live recorder), from
:func:`gear_analysis.synthetic.quasi_static_signals`.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gear_analysis.io.bag_reader import BEARING_FORCES_TOPIC, ENCODERS_TOPIC, GROUND_TRUTH_TOPIC
from gear_analysis.synthetic import quasi_static_signals
from gear_rig.contract.channels import GROUND_TRUTH_TYPE, SIGNAL_BLOCK_TYPE
from gear_rig.contract.typestore import rig_typestore

ROOT = Path(__file__).resolve().parents[1]
FS_HZ = 75_000.0
SHAFT_HZ = 1000.0 / 60.0
BLOCK = 750
CONFIG = (ROOT / 'config' / 'table1_rig.yaml').read_text()


def rig_signals(revolutions: float, *, runout_m: float = 0.0) -> dict:
    """``{topic: (names, units, data)}`` of the encoders and the 1b1 bearing force."""
    t = np.arange(int(FS_HZ * revolutions / SHAFT_HZ)) / FS_HZ
    phi = 2 * np.pi * SHAFT_HZ * t
    s = quasi_static_signals(phi, torque_n_m=20.0, runout_m=runout_m, modulation=0.02)
    theta = np.column_stack([-phi, s['theta_2_rad'], s['theta_2_rad']])
    return {ENCODERS_TOPIC: (('theta_1', 'theta_2', 'theta_out'), ('rad',) * 3, theta),
            BEARING_FORCES_TOPIC: (('1b1_x', '1b1_y', '1b1_loa'), ('N',) * 3,
                                   np.column_stack([s['force_n']] * 3))}


class BagFeeder:
    """Writes ground truth and SignalBlocks through an opened rosbags writer.

    ``segments`` lists the signal dicts of consecutive streams; each restarts at sample 0 (as
    after ``~/reset``) while the log time and stamps go on.
    """

    def __init__(self, writer) -> None:
        self.writer = writer
        self.store = rig_typestore()
        self.conns: dict = {}
        self.t0_ns = 0
        self.n_messages = 0

    def _conn(self, topic: str, msgtype: str):
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
        return self.conns[topic]

    def ground_truth(self, t_ns: int, scenario: str = 'synthetic') -> None:
        types = self.store.types
        msg = types[GROUND_TRUTH_TYPE](
            header=types['std_msgs/msg/Header'](
                stamp=types['builtin_interfaces/msg/Time'](sec=t_ns // 10**9,
                                                           nanosec=t_ns % 10**9),
                frame_id='rig'),
            first_sample_index=0, scenario=scenario, output_torque_n_m=20.0,
            input_speed_rad_s=-2 * math.pi * SHAFT_HZ, shaft_frequency_hz=SHAFT_HZ,
            gear_mesh_frequency_hz=28 * SHAFT_HZ, gear_faults=[], config_yaml=CONFIG)
        self.writer.write(self._conn(GROUND_TRUTH_TOPIC, GROUND_TRUTH_TYPE), t_ns,
                          self.store.serialize_cdr(msg, GROUND_TRUTH_TYPE))
        self.n_messages += 1

    def blocks(self, topics: dict):
        """Yield after each block (all topics) written; log time continues across calls."""
        types = self.store.types
        n = min(d.shape[0] for _, _, d in topics.values())
        for first in range(0, n, BLOCK):
            t_ns = self.t0_ns + int(round(first / FS_HZ * 1e9))
            for topic, (names, units, data) in topics.items():
                chunk = np.ascontiguousarray(data[first:first + BLOCK], dtype=float)
                msg = types[SIGNAL_BLOCK_TYPE](
                    header=types['std_msgs/msg/Header'](
                        stamp=types['builtin_interfaces/msg/Time'](sec=t_ns // 10**9,
                                                                   nanosec=t_ns % 10**9),
                        frame_id='rig'),
                    sample_rate_hz=FS_HZ, first_sample_index=first, n_samples=chunk.shape[0],
                    channel_names=list(names), units=list(units), data=chunk.ravel(),
                    data_f32=np.empty(0, dtype=np.float32))
                self.writer.write(self._conn(topic, SIGNAL_BLOCK_TYPE), t_ns,
                                  self.store.serialize_cdr(msg, SIGNAL_BLOCK_TYPE))
                self.n_messages += 1
            yield first
        self.t0_ns += int(round(n / FS_HZ * 1e9)) + 10**6


def write_rig_bag(path: Path, segments: list[dict], *, chunk_bytes: int | None = None,
                  close: bool = True) -> Path:
    """Write a bag of one or more stream segments; ``close=False`` leaves it as a kill would."""
    from gear_sim.io.bag_writer import CHUNK_BYTES, open_mcap_writer

    writer = open_mcap_writer(path, chunk_bytes=chunk_bytes or CHUNK_BYTES)
    feed = BagFeeder(writer)
    for topics in segments:
        feed.ground_truth(feed.t0_ns)
        for _ in feed.blocks(topics):
            pass
    if close:
        writer.close()
    else:
        writer.storage.bio.flush()   # what the OS has once the process is gone
    return path
