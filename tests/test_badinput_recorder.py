"""A recorder node killed with SIGKILL leaves a bag that gives back all but its open chunk.

The real ``gear_sim.ros.recorder_node`` records K ``SignalBlock`` messages of known, seeded
contents from a publisher process; once its MCAP file holds every complete chunk of those K
messages it is SIGKILLed (no shutdown, no summary, no ``metadata.yaml``). rosbags cannot open
the bag; ``read_bag(..., recover=True)`` must return a gap-free, bit-identical prefix of the K
blocks that holds at least every block that was in a complete chunk before the kill (read
while the recorder wrote), which is all but what one open chunk (``CHUNK_BYTES``) can hold.
"""
from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest
from live_support import N_CHANNELS, N_SAMPLES, expected_blocks, rig_env
from live_support import start_block_publisher, start_block_recorder

pytestmark = pytest.mark.live

K = 300
TOPIC = '/badinput_test/blocks'
SEED = 11


def _record_bytes() -> int:
    """File bytes one block costs at most: CDR + message record (31 B) + index entry (16 B)."""
    from gear_rig.contract.channels import SIGNAL_BLOCK_TYPE
    from gear_rig.contract.typestore import rig_typestore

    store = rig_typestore()
    t = store.types
    msg = t[SIGNAL_BLOCK_TYPE](
        header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=K, nanosec=0),
                                        frame_id=''),
        sample_rate_hz=75000.0, first_sample_index=K * N_SAMPLES, n_samples=N_SAMPLES,
        channel_names=['a', 'b', 'c'], units=['m'] * 3, data=np.zeros(N_SAMPLES * N_CHANNELS),
        data_f32=np.empty(0, dtype=np.float32))
    return len(store.serialize_cdr(msg, SIGNAL_BLOCK_TYPE)) + 31 + 16


def test_sigkilled_recorder_bag_is_recovered_up_to_its_last_chunk(tmp_path, ros_processes,
                                                                   ros_env):
    from gear_analysis.errors import AnalysisError
    from gear_analysis.io.bag_reader import read_bag
    from gear_analysis.io.mcap_recovery import recover_mcap
    from gear_sim.io.bag_writer import CHUNK_BYTES

    env = rig_env(ros_env)
    bag = tmp_path / 'bag'
    # hang guards (the publisher ends once its blocks are acknowledged; 120 / 90 s before)
    recorder = start_block_recorder(ros_processes, env, bag, TOPIC, timeout_s=600)
    publisher = start_block_publisher(ros_processes, env, K, TOPIC, SEED, timeout_s=300)
    out, err = publisher.communicate(timeout=310)
    assert publisher.returncode == 0 and 'acked' in out, err
    # Wait until the complete chunks in the file (read as recovery reads them, while the
    # recorder writes) hold all but what one open chunk can hold. No deadline of our own: a
    # recorder that never gets there is ended by its timeout(1) and fails the poll() check.
    lost = math.ceil(CHUNK_BYTES / (_record_bytes() - 16)) + 1
    mcap = bag / f'{bag.name}.mcap'
    before = 0
    while before < K - lost:
        assert recorder.poll() is None, recorder.communicate()
        time.sleep(0.05)
        before = len(recover_mcap(mcap).messages) if mcap.exists() else 0
    os.killpg(recorder.pid, signal.SIGKILL)       # the recorder and its timeout(1) wrapper
    recorder.communicate(timeout=30)
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(AnalysisError, match='--recover'):
        read_bag(bag)
    got = read_bag(bag, recover=True)
    ts = got.topics[TOPIC]
    n_blocks = ts.sample_index.size // N_SAMPLES
    assert ts.sample_index.size == n_blocks * N_SAMPLES
    np.testing.assert_array_equal(ts.sample_index, np.arange(n_blocks * N_SAMPLES))
    expected = expected_blocks(K, SEED)
    np.testing.assert_array_equal(ts.data.reshape(n_blocks, -1), expected[:n_blocks])
    # every block in a complete chunk before the kill is back, and the kill lost at most what
    # one open chunk holds
    assert n_blocks >= before >= K - lost, (n_blocks, before, lost, got.recovery)
    assert 'bytes were lost' in got.recovery or n_blocks == K
