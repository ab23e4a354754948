#!/usr/bin/env python3
"""Generate the README's topics and parameters tables from the code's own metadata.

The tables are never edited by hand: the topics table is read from the rig contract
(:mod:`gear_rig.contract.channels`: every module-level ``*_TOPIC`` name and ``*_TOPICS`` dict, the
message type and, for the sampled topics, the channel names and units of ``topic_channels``), the
parameters table from the rig-file dataclasses of :mod:`gear_sim.params` (every leaf field's
``spec()`` metadata: unit, closed range, description) with the value of the Table 1 rig file
``config/table1_rig.yaml``.
Everything is read at run time, so a new topic or parameter shows up on the next run.

In a markdown file each table sits between two markers::

    <!-- BEGIN GENERATED topics: scripts/gen_docs_tables.py -->
    ...
    <!-- END GENERATED topics -->

Usage (from the repository root; ``PYTHONPATH`` as for the tests, or the project venv)::

    python scripts/gen_docs_tables.py                  # print both sections
    python scripts/gen_docs_tables.py --write README.md  # replace them in place
    python scripts/gen_docs_tables.py --check README.md  # exit 1 and a diff if they drifted

``tests/test_docs_tables.py`` runs the check on ``README.md``.
"""
from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
import re
import sys
import typing
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[1]
TABLE1_RIG = REPO_ROOT / 'config' / 'table1_rig.yaml'
SECTIONS = ('topics', 'parameters')

#: slot count used to recognise the per-slot channel families of the mesh-force topic; any
#: ``name_0 .. name_{N-1}`` run of exactly this length is written ``name_0 .. name_{n-1}``
_PROBE_SLOTS = 5


# --------------------------------------------------------------------------------------------
# Markers
# --------------------------------------------------------------------------------------------

def begin_marker(section: str) -> str:
    """Opening marker line of a generated ``section``."""
    return f'<!-- BEGIN GENERATED {section}: scripts/gen_docs_tables.py -->'


def end_marker(section: str) -> str:
    """Closing marker line of a generated ``section``."""
    return f'<!-- END GENERATED {section} -->'


def _section_pattern(section: str) -> re.Pattern:
    begin, end = re.escape(begin_marker(section)), re.escape(end_marker(section))
    return re.compile(begin + r'\n(.*?)' + end, re.DOTALL)


def extract_section(text: str, section: str) -> str:
    """The text between the markers of ``section`` (exactly one pair must be present)."""
    matches = _section_pattern(section).findall(text)
    if len(matches) != 1:
        raise ValueError(f'expected one pair of "{section}" markers, found {len(matches)}: '
                         f'{begin_marker(section)!r} ... {end_marker(section)!r}')
    return matches[0]


def replace_section(text: str, section: str, body: str) -> str:
    """``text`` with the body of ``section`` replaced by ``body``."""
    extract_section(text, section)   # exactly one pair, else ValueError
    block = begin_marker(section) + '\n' + body + end_marker(section)
    return _section_pattern(section).sub(lambda _m: block, text)


# --------------------------------------------------------------------------------------------
# Topics
# --------------------------------------------------------------------------------------------

def _compress_slots(names: tuple[str, ...], n_slots: int) -> list[str]:
    """Write runs ``x_0 .. x_{n_slots-1}`` as ``x_0 .. x_{n-1}``; other names unchanged."""
    out: list[str] = []
    i = 0
    while i < len(names):
        m = re.fullmatch(r'(.+)_0', names[i])
        if m and tuple(names[i:i + n_slots]) == tuple(f'{m[1]}_{k}' for k in range(n_slots)) \
                and f'{m[1]}_{n_slots}' not in names:
            out.append(f'`{m[1]}_0` .. `{m[1]}_{{n-1}}`')
            i += n_slots
        else:
            out.append(f'`{names[i]}`')
            i += 1
    return out


def _channels_cell(names: tuple[str, ...], units: tuple[str, ...], n_slots: int) -> str:
    """Channel names grouped by unit, in order: ``a, b [rad]; c [m]``."""
    if len(names) != len(units):
        raise ValueError(f'{len(names)} channel names but {len(units)} units: {names}, {units}')
    groups: list[tuple[str, list[str]]] = []
    for name, unit in zip(names, units):
        if groups and groups[-1][0] == unit:
            groups[-1][1].append(name)
        else:
            groups.append((unit, [name]))
    parts = [', '.join(_compress_slots(tuple(group), n_slots)) + f' [{unit}]'
             for unit, group in groups]
    return '; '.join(parts)


def _message_type(channels: Any, name: str, topic: str) -> str | None:
    """Type of ``topic`` (of constant ``name``): ``TOPIC_TYPES[topic]``, else ``X_TYPE``.

    ``X`` is ``name`` without ``_TOPIC`` or ``_TOPICS``, shortened word by word from the end
    (``TACH_INPUT_TOPIC`` -> ``TACH_INPUT_TYPE``, then ``TACH_TYPE``), so topics
    that share a type can share one constant.
    """
    mapping = getattr(channels, 'TOPIC_TYPES', None)
    if isinstance(mapping, dict) and topic in mapping:
        return mapping[topic]
    words = re.sub(r'_TOPICS?$', '', name).split('_')
    for n in range(len(words), 0, -1):
        value = getattr(channels, '_'.join(words[:n]) + '_TYPE', None)
        if isinstance(value, str):
            return value
    return None


def contract_topics(channels: Any) -> list[tuple[str, str]]:
    """``(constant name, topic)`` of every topic the contract names, in definition order.

    Topics are the module-level strings whose name ends in ``_TOPIC`` and the string values of
    module-level dicts whose name ends in ``_TOPICS`` (``TACHOMETER_TOPICS['input']``). A topic
    met again under another name (an alias such as ``TRUTH_TRANSMISSION_ERROR_TOPIC``) is listed
    once, under its first name.
    """
    out: list[tuple[str, str]] = []
    seen: set[str] = set()
    for key, value in vars(channels).items():
        if key.endswith('_TOPIC') and isinstance(value, str):
            found = [(key, value)]
        elif key.endswith('_TOPICS') and isinstance(value, dict):
            found = [(key, v) for v in value.values() if isinstance(v, str)]
        else:
            continue
        for name, topic in found:
            if topic not in seen:
                seen.add(topic)
                out.append((name, topic))
    return out


def topic_rows(channels: Any) -> list[tuple[str, str, str]]:
    """``(topic, message type, channels)`` of every topic named in ``channels``.

    Topics are those of :func:`contract_topics`, in definition order. A topic in
    ``BLOCK_TOPICS`` or in ``topic_channels()`` is a ``SIGNAL_BLOCK_TYPE``
    topic with those channels; any other takes its type from :func:`_message_type`. A topic
    without a type is an error (the contract is incomplete).
    """
    block_topics = tuple(getattr(channels, 'BLOCK_TOPICS', ()))
    per_topic = channels.topic_channels(_PROBE_SLOTS) if hasattr(channels, 'topic_channels') \
        else {}
    rows = []
    for name, topic in contract_topics(channels):
        if topic in block_topics or topic in per_topic:
            msg_type = channels.SIGNAL_BLOCK_TYPE
        else:
            msg_type = _message_type(channels, name, topic)
            if msg_type is None:
                raise ValueError(f'{channels.__name__}.{name} = {topic!r} has no message type: '
                                 f'define {re.sub(r"_TOPICS?$", "", name)}_TYPE, an entry of '
                                 'TOPIC_TYPES or list it in BLOCK_TOPICS')
        if topic in per_topic:
            cell = _channels_cell(*per_topic[topic], _PROBE_SLOTS)
        elif topic in block_topics:
            raise ValueError(f'{topic!r} is a block topic but topic_channels() lacks it')
        else:
            cell = '-'
        rows.append((topic, msg_type.replace('/msg/', '/'), cell))
    return rows


def topics_table() -> str:
    """The markdown topics table (ends with a newline)."""
    from gear_rig.contract import channels
    lines = ['| topic | message | channels [unit] |', '|---|---|---|']
    lines += [f'| `{t}` | `{m}` | {c} |' for t, m, c in topic_rows(channels)]
    lines.append('')
    lines.append('Generated from `gear_rig.contract.channels`; `n` = mesh slots per flank side '
                 '(4 for Table 1).')
    return '\n'.join(lines) + '\n'


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------

def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _brace(names: list[str]) -> str:
    """``['gear_1', 'gear_2']`` -> ``gear_{1,2}`` (common prefix kept outside the braces)."""
    prefix = names[0]
    for n in names[1:]:
        while not n.startswith(prefix):
            prefix = prefix[:-1]
    return prefix + '{' + ','.join(n[len(prefix):] for n in names) + '}'


def parameter_leaves(cls: type, prefix: str = '') -> list[tuple[str, Any, dataclasses.Field,
                                                              tuple[str, ...]]]:
    """Every leaf of a parameter dataclass as ``(display key, type, field, real keys)``.

    Sibling groups of the same dataclass type (``faults.gear_1``, ``faults.gear_2``) are listed
    once, as ``faults.gear_{1,2}.<leaf>``; ``real keys`` are the dotted keys the row stands for.
    """
    hints = typing.get_type_hints(cls)
    fields = dataclasses.fields(cls)
    out = []
    done: set[str] = set()
    for f in fields:
        if f.name in done:
            continue
        tp = hints[f.name]
        if _is_dataclass_type(tp):
            same = [g.name for g in fields if hints[g.name] is tp]
            done.update(same)
            shown = _brace(same) if len(same) > 1 else f.name
            for key, leaf_tp, leaf, real in parameter_leaves(tp):
                out.append((f'{prefix}{shown}.{key}', leaf_tp, leaf,
                            tuple(f'{prefix}{g}.{r}' for g in same for r in real)))
        else:
            out.append((prefix + f.name, tp, f, (prefix + f.name,)))
    return out


def _float(x: float) -> str:
    """``1e+09`` -> ``1e9``, ``8.4e-05`` -> ``8.4e-5``; otherwise ``:g``."""
    return re.sub(r'e([+-])0*(\d)', lambda m: 'e' + m[1].replace('+', '') + m[2], f'{x:g}')


def _number(x: float, integer: bool) -> str:
    if integer:
        return str(int(x))
    if abs(abs(x) - 2 * math.pi) < 1e-12:
        return '-2 pi' if x < 0 else '2 pi'
    return _float(x)


def _range_cell(tp: Any, f: dataclasses.Field) -> str:
    if tp is str:   # a choice: the allowed values are in its description
        return '-'
    lo, hi = f.metadata['range']
    elem = typing.get_args(tp)[0] if typing.get_origin(tp) is tuple else tp
    text = f'[{_number(lo, elem is int)}, {_number(hi, elem is int)}]'
    if typing.get_origin(tp) is tuple:
        n_max = f.metadata.get('n_max')
        text = f'each in {text}' + (f', at most {n_max} values' if n_max is not None else '')
    return text


def _value_cell(value: Any) -> str:
    if isinstance(value, tuple):
        return '[' + ', '.join(_value_cell(v) for v in value) + ']'
    if isinstance(value, bool) or isinstance(value, (int, str)):
        return str(value)
    return _float(value)


def _lookup(cfg: Any, dotted: str) -> Any:
    for part in dotted.split('.'):
        cfg = getattr(cfg, part)
    return cfg


def parameters_table() -> str:
    """The markdown parameters table of the rig file (ends with a newline)."""
    from gear_sim import params
    cfg = params.load_config(TABLE1_RIG)
    lines = ['| key | unit | range | Table 1 rig | meaning |', '|---|---|---|---|---|']
    for key, tp, f, real in parameter_leaves(params.RigConfig):
        values = []
        for k in real:   # one value when the siblings agree, else each in turn
            v = _value_cell(_lookup(cfg, k))
            if v not in values:
                values.append(v)
        doc = ' '.join(str(f.metadata['doc']).split()).replace('|', '\\|')
        lines.append(f'| `{key}` | {f.metadata["unit"]} | {_range_cell(tp, f)} | '
                     f'{" / ".join(values)} | {doc} |')
    lines.append('')
    lines.append('Generated from the `spec()` metadata of `gear_sim.params` and '
                 '`config/table1_rig.yaml`; unit `1` = dimensionless; ranges are closed.')
    return '\n'.join(lines) + '\n'


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

def render(section: str) -> str:
    """Body of one generated section."""
    if section == 'topics':
        return topics_table()
    if section == 'parameters':
        return parameters_table()
    raise ValueError(f'unknown section {section!r} (known: {", ".join(SECTIONS)})')


def check(text: str, sections=SECTIONS) -> list[str]:
    """Unified diffs of every section of ``text`` that differs from the generator's output."""
    diffs = []
    for section in sections:
        have, want = extract_section(text, section), render(section)
        if have != want:
            diffs.append(''.join(difflib.unified_diff(
                have.splitlines(True), want.splitlines(True),
                f'{section} (in the file)', f'{section} (generated)')))
    return diffs


def main(argv: list[str] | None = None) -> int:
    """Print, write or check the generated sections; see the module docstring."""
    p = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--write', metavar='FILE', type=Path,
                      help='replace the generated sections of FILE in place')
    mode.add_argument('--check', metavar='FILE', type=Path,
                      help='exit 1 with a diff when the sections of FILE differ')
    p.add_argument('--section', choices=SECTIONS, action='append',
                   help='only this section (repeatable; default: all)')
    args = p.parse_args(argv)
    sections = tuple(args.section or SECTIONS)
    if args.check:
        diffs = check(args.check.read_text(encoding='utf-8'), sections)
        for d in diffs:
            sys.stdout.write(d)
        if diffs:
            print(f'{args.check}: generated sections out of date; run '
                  f'scripts/gen_docs_tables.py --write {args.check}', file=sys.stderr)
        return 1 if diffs else 0
    if args.write:
        text = args.write.read_text(encoding='utf-8')
        for section in sections:
            text = replace_section(text, section, render(section))
        args.write.write_text(text, encoding='utf-8')
        return 0
    for section in sections:
        sys.stdout.write(begin_marker(section) + '\n' + render(section) + end_marker(section)
                         + '\n\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
