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
import types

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
        if tp is str:   # a choice (simulation.integrator): its values are in the description
            assert range_cell == '-', name
            continue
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
            if isinstance(v, str):
                assert value == v, (real, v)
                continue
            cells = value.split(' / ')   # siblings that differ are listed in turn
            assert any(float(c) == pytest.approx(v, rel=1e-5, abs=0.0) for c in cells), (real, v)
            checked += 1
    assert checked >= 40   # 56 scalar leaves today; the bound only guards against an empty table


def test_topics_table_lists_every_topic_channel_and_unit():
    rows = {t.strip('`'): (m, c) for t, m, c in _rows(gen.topics_table())}
    # every *_TOPIC string and every value of a *_TOPICS dict (the tachometers), aliases once
    topics = {v for k, v in vars(channels).items() if k.endswith('_TOPIC')}
    topics |= {t for k, v in vars(channels).items() if k.endswith('_TOPICS')
               and isinstance(v, dict) for t in v.values()}
    assert len(rows) == len(_rows(gen.topics_table()))   # no topic listed twice
    assert sorted(rows) == sorted(topics)
    for topic in channels.TACHOMETER_TOPICS.values():
        assert rows[topic] == ('`gear_msgs/TachPulses`', '-')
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


def _slug(heading: str) -> str:
    """GitHub's anchor of a markdown heading: lower case, punctuation dropped, spaces -> '-'."""
    text = heading.strip().lower().replace('`', '')
    return re.sub(r'[^\w\- ]', '', text).replace(' ', '-')


def _anchors(path) -> set[str]:
    anchors: set[str] = set()
    in_code = False
    for line in path.read_text(encoding='utf-8').splitlines():
        if line.startswith('```'):
            in_code = not in_code
        elif not in_code and (m := re.match(r'#{1,6} (.+)', line)):
            base = _slug(m[1])
            slug, k = base, 0
            while slug in anchors:   # repeated headings get -1, -2, ...
                k += 1
                slug = f'{base}-{k}'
            anchors.add(slug)
    return anchors


def test_links_between_readme_and_docs_resolve():
    pages = [README, *sorted((REPO_ROOT / 'docs').glob('*.md'))]
    assert len(pages) >= 7   # README + setup, mesh, dynamics, analysis, live_rig, measurements
    broken = []
    for page in pages:
        text = re.sub(r'```.*?```', '', page.read_text(encoding='utf-8'), flags=re.DOTALL)
        for target in re.findall(r'\]\(([^)\s]+)\)', text):
            if re.match(r'[a-z]+://', target):
                continue
            file_part, _, anchor = target.partition('#')
            dest = (page.parent / file_part).resolve() if file_part else page
            if not dest.exists():
                broken.append(f'{page.name}: {target} (no such file)')
            elif anchor and dest.suffix == '.md' and anchor not in _anchors(dest):
                broken.append(f'{page.name}: {target} (no such heading)')
    assert not broken, '\n'.join(broken)


def test_topic_rows_of_a_contract_written_another_way():
    # a contract with relative names, a shared type constant and a topic lacking a type: the
    # generator must follow the first two and name the third
    contract = types.ModuleType('contract')
    contract.SIGNAL_BLOCK_TYPE = 'gear_msgs/msg/SignalBlock'
    contract.TACH_TYPE = 'gear_msgs/msg/TachPulses'
    contract.ENCODERS_TOPIC = 'gear_rig/encoders'
    contract.TACH_INPUT_TOPIC = 'gear_rig/tach/input'
    contract.BLOCK_TOPICS = (contract.ENCODERS_TOPIC,)
    contract.topic_channels = lambda n: {contract.ENCODERS_TOPIC: (('theta_1', 'lte'),
                                                                   ('rad', 'rad'))}
    assert gen.topic_rows(contract) == [
        ('gear_rig/encoders', 'gear_msgs/SignalBlock', '`theta_1`, `lte` [rad]'),
        ('gear_rig/tach/input', 'gear_msgs/TachPulses', '-')]
    contract.DIAGNOSIS_TOPIC = 'gear_rig/diagnosis'
    with pytest.raises(ValueError, match='DIAGNOSIS_TOPIC .* define DIAGNOSIS_TYPE'):
        gen.topic_rows(contract)


def test_readme_architecture_names_every_package_folder_and_module():
    # issue 13: "the README's architecture section matches the folders"; a new subpackage or
    # top-level module must be added to the tree in README.md ("## Architecture")
    text = README.read_text(encoding='utf-8')
    start = text.index('## Architecture')
    section = text[start:text.index('\n## ', start + 1)]
    missing = []
    for pkg in ('gear_rig', 'gear_sim', 'gear_analysis'):
        # the package's own part of the tree: its header line and the indented lines below it
        tree = re.search(rf'^src/{pkg}/{pkg}/\n((?:[ \t]+.*\n)+)', section, re.MULTILINE)
        assert tree, f'no "src/{pkg}/{pkg}/" block in the README architecture tree'
        root = REPO_ROOT / 'src' / pkg / pkg
        for path in sorted(root.iterdir()):
            if path.is_dir() and (path / '__init__.py').exists():
                name = path.name + '/'
            elif path.suffix == '.py' and path.stem not in ('__init__', '__main__'):
                name = path.name
            else:
                continue
            if not re.search(r'(?<![\w/])' + re.escape(name), tree[1]):
                missing.append(f'src/{pkg}/{pkg}/{name}')
    assert not missing, f'not in the README architecture tree: {missing}'
