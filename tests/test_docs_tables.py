"""The README's generated tables: equal to what the generator prints, complete, and exact.

The generator (``scripts/gen_docs_tables.py``) reads the rig contract and the parameter metadata
at run time; these tests fail when the README drifts from the code (regenerate with
``python scripts/gen_docs_tables.py --write README.md``). Completeness and values are checked
against paths that share no code with the generator: ``gear_sim.params.flat_parameters`` (the
walk the simulator node declares its ROS parameters from) and ``load_config`` on the rig file.
"""
from __future__ import annotations

import importlib.util
import math
import re

import pytest
from conftest import REPO_ROOT

from gear_rig.contract import channels
from gear_sim import params

spec = importlib.util.spec_from_file_location('gen_docs_tables',
                                              REPO_ROOT / 'scripts' / 'gen_docs_tables.py')
gen = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gen)

README = REPO_ROOT / 'README.md'


def _rows(table: str) -> list[list[str]]:
    """Cells of the body rows of a markdown table (header and rule skipped)."""
    rows = [line for line in table.splitlines() if line.startswith('|')][2:]
    return [[c.strip() for c in re.split(r'(?<!\\)\|', line)[1:-1]] for line in rows]


def _expand(key: str) -> list[str]:
    """``faults.gear_{1,2}.x`` -> ``['faults.gear_1.x', 'faults.gear_2.x']``."""
    m = re.search(r'\{([^}]*)\}', key)
    if not m:
        return [key]
    return [k for alt in m[1].split(',') for k in _expand(key[:m.start()] + alt + key[m.end():])]


@pytest.mark.parametrize('section', gen.SECTIONS)
def test_readme_section_equals_generator_output(section):
    text = README.read_text(encoding='utf-8')
    assert gen.check(text, (section,)) == [], (
        f'README.md "{section}" table is out of date: run '
        'python scripts/gen_docs_tables.py --write README.md')


def test_check_reports_a_drifted_row_and_write_repairs_it():
    text = README.read_text(encoding='utf-8')
    body = gen.extract_section(text, 'parameters')
    row = next(line for line in body.splitlines() if line.startswith('| `gears.module_m`'))
    drifted = text.replace(row, row.replace('[0.0001, 0.1]', '[0.0001, 0.2]'))
    assert drifted != text
    diffs = gen.check(drifted)
    assert len(diffs) == 1 and '-' + row.replace('[0.0001, 0.1]', '[0.0001, 0.2]') in diffs[0]
    assert '+' + row in diffs[0]
    assert gen.replace_section(drifted, 'parameters', gen.render('parameters')) == text


def test_missing_or_duplicated_markers_are_errors():
    body = gen.begin_marker('topics') + '\nx\n' + gen.end_marker('topics') + '\n'
    assert gen.extract_section(body, 'topics') == 'x\n'
    with pytest.raises(ValueError, match='found 0'):
        gen.extract_section('no markers here', 'topics')
    with pytest.raises(ValueError, match='found 2'):
        gen.extract_section(body + body, 'topics')


def test_parameters_table_lists_every_leaf_with_its_metadata():
    rows = {key: cells for key, *cells in _rows(gen.parameters_table())}
    shown = {real: key for key in rows for real in _expand(key.strip('`'))}
    leaves = params.flat_parameters(params.RigConfig)
    assert sorted(shown) == sorted(name for name, _tp, _f in leaves)
    for name, tp, f in leaves:
        unit, range_cell, _value, doc = rows[shown[name]]
        assert unit == f.metadata['unit'], name
        assert ' '.join(f.metadata['doc'].split()) == doc, name
        lo, hi = f.metadata['range']
        numbers = re.findall(r'-?\d+(?:\.\d+)?(?:e-?\d+)?(?: pi)?', range_cell)
        got = [float(x[:-3]) * math.pi if x.endswith(' pi') else float(x) for x in numbers[:2]]
        assert got == pytest.approx([lo, hi], rel=1e-5), (name, range_cell)


def test_parameters_table_values_are_the_table1_rig_file():
    cfg = params.load_config(gen.TABLE1_RIG)
    checked = 0
    for key, _unit, _range, value, _doc in _rows(gen.parameters_table()):
        for real in _expand(key.strip('`')):
            v = cfg
            for part in real.split('.'):
                v = getattr(v, part)
            if isinstance(v, tuple):
                assert value.startswith('[') and value.endswith(']')
                continue
            cells = value.split(' / ')   # siblings that differ are listed in turn
            assert any(float(c) == pytest.approx(v, rel=1e-5, abs=0.0) for c in cells), (real, v)
            checked += 1
    assert checked >= 40   # 56 scalar leaves today; the bound only guards against an empty table


def test_topics_table_lists_every_topic_channel_and_unit():
    rows = {t.strip('`'): (m, c) for t, m, c in _rows(gen.topics_table())}
    topics = [v for k, v in vars(channels).items() if k.endswith('_TOPIC')]
    assert sorted(rows) == sorted(topics)
    n_slots = 4   # Table 1: the tables span 3.07 pitches (docs/dynamics.md)
    for topic, (names, units) in channels.topic_channels(n_slots).items():
        msg, cell = rows[topic]
        assert msg == '`gear_msgs/SignalBlock`'
        for name, unit in zip(names, units):
            slot = re.fullmatch(r'(.+)_\d+', name)
            family = f'`{slot[1]}_0` .. `{slot[1]}_{{n-1}}`' if slot else None
            shown = family if family and family in cell else f'`{name}`'
            assert shown in cell, (topic, name)
            # the unit printed after the name's group is the channel's unit
            after = cell[cell.index(shown):]
            assert after[after.index('[') + 1:after.index(']')] == unit, (topic, name)
    assert rows[channels.GROUND_TRUTH_TOPIC][0] == '`gear_msgs/GroundTruth`'
    assert rows[channels.CLOCK_TOPIC][0] == '`rosgraph_msgs/Clock`'
