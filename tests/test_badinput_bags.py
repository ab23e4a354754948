"""Broken, truncated, killed and restarted bags: one-line exit 2, or recovered and said so.

Regression tests of issue 12: every broken-bag case there is exit 2 with one line; a bag whose
writer was killed (SIGKILL, for real, below) gives back every complete chunk with
``--recover``; a stream restart inside a bag is a segment boundary, reported, never merged.
Bags are written by :mod:`badinput_bags` through the rig's own MCAP writer.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from badinput_bags import BLOCK, FS_HZ, rig_signals, write_rig_bag
from gear_analysis.cli import main
from gear_analysis.errors import AnalysisError
from gear_analysis.io.bag_reader import ENCODERS_TOPIC, read_bag
from gear_analysis.io.mcap_recovery import recover_mcap

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory) -> Path:
    """A closed 10.6-revolution bag (enough for the default 8-revolution window)."""
    return write_rig_bag(tmp_path_factory.mktemp('good') / 'bag', [rig_signals(10.6)])


def _copy(bag: Path, dest: Path) -> Path:
    shutil.copytree(bag, dest)
    return dest


def _mcap(bag: Path) -> Path:
    return next(bag.glob('*.mcap'))


def _exit_2_one_line(argv, capsys, message: str) -> str:
    assert main(argv) == 2, argv
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert '\n' not in err and 'Traceback' not in err and err.startswith('gear-analysis: '), err
    assert message in err, err
    return err


def test_folder_and_metadata_cases_exit_2(tmp_path, good_bag, capsys):
    empty = tmp_path / 'empty'
    empty.mkdir()
    _exit_2_one_line(['diagnose', str(empty)], capsys, 'is empty: not a rosbag2 bag folder')
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'notes.txt').write_text('hello')
    _exit_2_one_line(['report', str(junk), '--output', str(tmp_path / 'r')], capsys,
                     'has no metadata.yaml')
    no_meta = _copy(good_bag, tmp_path / 'no_meta')
    (no_meta / 'metadata.yaml').unlink()
    _exit_2_one_line(['diagnose', str(no_meta)], capsys, '--recover reads its complete chunks')
    rng = np.random.default_rng(2026)
    for k, body in enumerate([b'', b'{{{{ :\n', rng.bytes(3000), 'rosbag2_bagfile_information: 7'
                              .encode(), (good_bag / 'metadata.yaml').read_text()
                              .replace('version: 9', 'version: banana').encode()]):
        bad = _copy(good_bag, tmp_path / f'meta{k}')
        (bad / 'metadata.yaml').write_bytes(body)
        _exit_2_one_line(['diagnose', str(bad)], capsys, 'not a readable bag')
    assert not (tmp_path / 'r').exists()


def test_random_bytes_and_bad_config_exit_2(tmp_path, good_bag, capsys):
    rng = np.random.default_rng(7)
    rnd = tmp_path / 'rnd'
    rnd.mkdir()
    (rnd / 'rnd.mcap').write_bytes(rng.bytes(20000))
    shutil.copy(good_bag / 'metadata.yaml', rnd / 'metadata.yaml')
    _exit_2_one_line(['diagnose', str(rnd)], capsys, 'not a readable bag')
    _exit_2_one_line(['diagnose', str(rnd), '--recover'], capsys, 'no MCAP magic')
    for name, body, message in (('cfg.bin', rng.bytes(3000), 'binary'),
                                ('cfg16.yaml', 'gears: {}'.encode('utf-16-le'), 'binary'),
                                ('latin.yaml', 'gears: Mößbauer'.encode('latin-1'), 'UTF-8'),
                                ('deep.yaml', ('[' * 3000).encode(), 'configuration'),
                                ('big.yaml', ('gears: {n_teeth_1: ' + '9' * 5000 + '}').encode(),
                                 'configuration')):
        (tmp_path / name).write_bytes(body)
        _exit_2_one_line(['diagnose', str(good_bag), '--config', str(tmp_path / name)], capsys,
                         message)
    _exit_2_one_line(['diagnose', str(good_bag), '--config', str(tmp_path / 'none')], capsys,
                     'no such file')
    _exit_2_one_line(['diagnose', str(good_bag), '--segment', '5'], capsys,
                     'has 1 stream segment(s); segment 5 does not exist')
    with pytest.raises(SystemExit) as info:      # argparse: usage and status 2
        main(['diagnose', str(good_bag), '--revolutions', '0'])
    assert info.value.code == 2 and 'must be at least 1' in capsys.readouterr().err
    for value, why in (('0', 'must be at least 1, got 0'), ('1001', 'must be at most 1000'),
                       ('4.5', "expected a whole number, got '4.5'")):
        with pytest.raises(SystemExit) as info:
            main(['diagnose', str(good_bag), '--vibration-revolutions', value])
        assert info.value.code == 2 and why in capsys.readouterr().err


def test_unwritable_report_folder_is_exit_1(tmp_path, good_bag, capsys):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder')
    assert main(['report', str(good_bag), '--output', str(blocker / 'sub')]) == 1
    err = capsys.readouterr().err.strip()
    assert '\n' not in err and err.startswith('gear-analysis: cannot write the report: '), err


def test_truncated_mcap_exit_2_without_recover_and_prefix_with_it(tmp_path, good_bag, capsys):
    size = _mcap(good_bag).stat().st_size
    full = read_bag(good_bag).topics[ENCODERS_TOPIC]
    for frac in (0.0, 0.004, 0.3, 0.77, 0.93, 0.999):
        cut = _copy(good_bag, tmp_path / f'cut{frac}')
        with open(_mcap(cut), 'r+b') as fh:
            fh.truncate(int(frac * size))
        _exit_2_one_line(['diagnose', str(cut)], capsys, 'not a readable bag')
        try:
            got = read_bag(cut, recover=True)
        except AnalysisError as exc:
            # only a cut inside the first chunk (before any encoder block) leaves nothing
            assert frac < 0.1, exc
            continue
        assert got.recovery and ('bytes were lost' in got.recovery
                                 or 'data section is complete' in got.recovery)
        if ENCODERS_TOPIC not in got.topics:
            assert frac < 0.1      # the cut is inside the first chunk: nothing to give back
            continue
        enc = got.topics[ENCODERS_TOPIC]
        n = enc.sample_index.size
        # everything recovered is the exact prefix of the recording, in whole blocks
        assert n > 0 and (n % BLOCK == 0 or n == full.sample_index.size)
        np.testing.assert_array_equal(enc.sample_index, np.arange(n))
        np.testing.assert_array_equal(enc.data, full.data[:n])


def test_recovered_bag_is_diagnosed_and_says_so(tmp_path, good_bag, capsys):
    cut = _copy(good_bag, tmp_path / 'cut')
    (cut / 'metadata.yaml').unlink()
    with open(_mcap(cut), 'r+b') as fh:
        fh.truncate(_mcap(cut).stat().st_size - 300)   # the summary and part of the last chunk
    assert main(['diagnose', str(cut), '--recover', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['bag_notes']['recovered'].startswith('recovered ')
    assert out['window']['gaps'] == []
    assert main(['diagnose', str(cut), '--recover']) == 0
    assert capsys.readouterr().out.startswith('bag recovered: recovered ')


def test_a_stream_restart_is_a_segment_not_an_overwrite(tmp_path, capsys):
    first, second = rig_signals(10.6), rig_signals(10.6, runout_m=7e-6)
    bag = write_rig_bag(tmp_path / 'reset', [first, second])
    got = read_bag(bag)
    segs = got.segments[ENCODERS_TOPIC]
    n = first[ENCODERS_TOPIC][2].shape[0]
    assert [(s.first_sample_index, s.end_sample_index) for s in segs] == [(0, n), (0, n)]
    # the last segment is analysed by default, whole and unmixed
    np.testing.assert_array_equal(got.topics[ENCODERS_TOPIC].data, second[ENCODERS_TOPIC][2])
    one = read_bag(bag, segment=0)
    np.testing.assert_array_equal(one.topics[ENCODERS_TOPIC].data, first[ENCODERS_TOPIC][2])
    with pytest.raises(AnalysisError, match='has 2 stream segment'):
        read_bag(bag, segment=2)
    assert main(['diagnose', str(bag), '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['bag_notes']['n_segments'] == 2 and out['bag_notes']['segment'] == 2
    assert main(['diagnose', str(bag)]) == 0
    text = capsys.readouterr().out
    assert 'the stream restarts 1 time(s)' in text and 'analysed segment 2 of 2' in text
    assert 'fault = runout' in text
    assert main(['diagnose', str(bag), '--segment', '1']) == 0
    assert 'fault = healthy' in capsys.readouterr().out


def test_resent_block_is_a_duplicate_not_a_restart():
    from types import SimpleNamespace

    from gear_analysis.io.bag_reader import split_segments

    def block(first, value):
        return SimpleNamespace(first_sample_index=first, n_samples=2, data=[value, value],
                               data_f32=[])

    b0, b1, b2 = block(0, 1.0), block(2, 2.0), block(4, 3.0)
    again = block(2, 2.0)                      # b1 re-sent: same index, length and samples
    r0, r1 = block(0, 9.0), block(2, 8.0)      # after a restart: index 0 again, new samples
    segments, n_dup = split_segments([b0, b1, again, b2, r0, r1])
    assert n_dup == 1
    assert segments == [[b0, b1, b2], [r0, r1]]
    # the same index with different samples is a restart, never dropped as a "duplicate"
    segments, n_dup = split_segments([b0, b1, block(2, 5.0)])
    assert n_dup == 0 and segments == [[b0, b1], [segments[1][0]]]


KILLED_WRITER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    sys.path.insert(0, {tests!r})
    from badinput_bags import BagFeeder, rig_signals
    from gear_sim.io.bag_writer import open_mcap_writer

    writer = open_mcap_writer(Path({bag!r}), chunk_bytes=64 * 1024)
    feed = BagFeeder(writer)
    feed.ground_truth(0)
    chunks = 0
    for _ in feed.blocks(rig_signals(12.0)):
        if len(writer.storage.chunks) != chunks:
            chunks = len(writer.storage.chunks)
            still_open = sum(len(v) for v in writer.storage.chunk.msgs.values())
            print('flushed', feed.n_messages - still_open, flush=True)
    print('done', flush=True)
    while True:          # a recorder waiting for more: the parent kills it
        time.sleep(0.05)
""")


def test_sigkilled_writer_gives_back_every_complete_chunk(tmp_path):
    bag = tmp_path / 'killed'
    script = KILLED_WRITER.format(tests=str(ROOT / 'tests'), bag=str(bag))
    proc = subprocess.Popen(['timeout', '--kill-after=5', '300', sys.executable, '-c', script],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    seen = []
    for line in proc.stdout:
        if line.startswith('flushed'):
            seen.append(int(line.split()[1]))
        if len(seen) >= 6 or line.startswith('done'):
            break
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    rest, err = proc.stdout.read(), proc.stderr.read()   # through the buffers iteration used
    seen += [int(x.split()[1]) for x in rest.splitlines() if x.startswith('flushed')]
    assert len(seen) >= 6, err
    assert not (bag / 'metadata.yaml').exists()
    rec = recover_mcap(next(bag.glob('*.mcap')))
    assert not rec.closed
    # every chunk the writer reported flushed is back: the kill lost at most the open one
    # (or it struck between a flush and its report: then more than the last report is back)
    n = len(rec.messages)
    assert n >= seen[5] and (n in seen or n > max(seen)), (n, seen)
    got = read_bag(bag, recover=True)
    enc = got.topics[ENCODERS_TOPIC]
    np.testing.assert_array_equal(enc.sample_index, np.arange(enc.sample_index.size))
    expected = rig_signals(12.0)[ENCODERS_TOPIC][2][:enc.sample_index.size]
    np.testing.assert_array_equal(enc.data, expected)
    assert got.n_segments == 1 and got.ground_truth
    assert enc.fs_hz == FS_HZ
