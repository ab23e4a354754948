"""The rig contract is written once (issue 13): topic names, and thin node files.

Scans the source under ``src/`` (Python files, parsed with :mod:`ast`; docstrings are prose and
are left out) for string literals that name a topic of :mod:`gear_rig.contract.channels`, in its
relative or its root-namespace form, alone or inside a longer string (``'topic:channel'``, an
f-string part). Each must appear exactly once: its definition in ``channels.py``.
"""
from __future__ import annotations

import ast
import re

import pytest
from conftest import REPO_ROOT

from gear_rig.contract import channels

SRC = REPO_ROOT / 'src'
TOPICS = (channels.ENCODERS, channels.TRANSMISSION_ERROR, channels.BEARING_FORCES,
          channels.MESH_FORCES, channels.ACCELEROMETERS, channels.GROUND_TRUTH,
          channels.DIAGNOSIS, channels.TRUTH_ENCODERS, *channels.TACHOMETERS.values(),
          channels.CLOCK, channels.DIAGNOSTICS_TOPIC)
#: the node files: a thin shell each (issue 13: "about 300 lines at most")
NODE_FILES = ('gear_sim/gear_sim/ros/simulator_node.py', 'gear_sim/gear_sim/ros/recorder_node.py',
              'gear_analysis/gear_analysis/ros/analyzer_node.py')
NODE_MAX_LINES = 310


def _docstrings(tree) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                ids.add(id(body[0].value))
    return ids


def _literals() -> list[tuple[str, int, str]]:
    out = []
    for path in sorted(SRC.rglob('*.py')):
        if 'build' in path.relative_to(SRC).parts or 'install' in path.relative_to(SRC).parts:
            continue
        tree = ast.parse(path.read_text(encoding='utf-8'))
        skip = _docstrings(tree)
        out += [(str(path.relative_to(SRC)), node.lineno, node.value) for node in ast.walk(tree)
                if isinstance(node, ast.Constant) and isinstance(node.value, str)
                and id(node) not in skip]
    return out


def _names(topic: str, text: str) -> bool:
    if topic == channels.CLOCK:            # a common word: only the name itself
        return text in (channels.CLOCK, channels.CLOCK_TOPIC)
    return re.search(r'(?<![\w/])/?' + re.escape(topic.lstrip('/')) + r'(?![\w/])',
                     text) is not None


@pytest.mark.parametrize('topic', TOPICS)
def test_each_topic_name_is_written_once_in_src(topic):
    hits = [(f, line) for f, line, text in _literals() if _names(topic, text)]
    assert [f for f, _ in hits] == ['gear_rig/gear_rig/contract/channels.py'], (
        f'{topic!r} written as a literal at {hits}; use gear_rig.contract.channels')


def test_the_scan_sees_a_literal_outside_the_contract():
    # the check can fail: a module of this suite's own making, parsed as the scan parses src/
    tree = ast.parse('"""doc: gear_rig/encoders."""\nTOPIC = "/gear_rig/encoders:theta_1"\n')
    skip = _docstrings(tree)
    texts = [n.value for n in ast.walk(tree)
             if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in skip]
    assert texts == ['/gear_rig/encoders:theta_1'] and _names(channels.ENCODERS, texts[0])
    assert not _names(channels.ENCODERS, 'gear_rig/encoders_old')
    assert not _names(channels.TRUTH_ENCODERS, channels.ENCODERS_TOPIC)


@pytest.mark.parametrize('rel', NODE_FILES)
def test_node_files_are_thin(rel):
    n = len((SRC / rel).read_text(encoding='utf-8').splitlines())
    assert n <= NODE_MAX_LINES, f'{rel}: {n} lines; move plain logic out of the node'
