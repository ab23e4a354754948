"""``gear-analysis``: offline diagnosis of a rig recording (rosbag2 bag).

``gear-analysis diagnose BAG [--json]`` prints the verdict per gear or pair; ``gear-analysis
report BAG --output DIR`` writes PNG figures and ``index.md``. Both run
:func:`gear_analysis.diagnosis.sources.diagnose` with ``--source vibration|lte|auto`` (the
accelerometers and tachometers, the transmission error from the measured encoders, or every
source the bag allows); ``--json`` has the primary verdict at the top level and one entry per
source. The JSON schema is in docs/analysis.md.

Exit statuses (every failure prints exactly one line on stderr, ``gear-analysis: ...``):

=====  =====================================================================================
0      success (also for a recovered bag: the output says it was recovered)
1      the report cannot be written (output folder refused by the disk)
2      bad input: no bag, an empty folder, a broken or truncated bag (without ``--recover``),
       a broken ``metadata.yaml``, an unreadable ``--config``, too little data, a missing topic
4      internal error (a bug: please report it; ``GEAR_ANALYSIS_DEBUG=1`` shows the traceback)
130    interrupted (SIGINT); 143: terminated (SIGTERM)
=====  =====================================================================================

``--recover`` reads an MCAP bag that its writer never closed (a killed recorder, a truncated
copy) up to its last complete chunk; ``--segment N`` picks the stream segment of a bag whose
stream restarted (``~/reset`` while recording; default: the last). Both are reported.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path

from gear_analysis.io.bag_reader import ACCELEROMETERS_TOPIC
from gear_analysis.io.bag_reader import DEFAULT_VIBRATION, ENCODERS_TOPIC, FALLBACK_VIBRATION
from gear_analysis.io.bag_reader import TRANSMISSION_ERROR_TOPIC, read_bag, rig_signals_from_bag
from gear_analysis.io.bag_reader import truth_fault
from gear_analysis.errors import AnalysisError
from gear_analysis.diagnosis.pipeline import MAX_WINDOW_REVOLUTIONS, AnalysisSettings
from gear_analysis.diagnosis.sources import SOURCES, diagnose


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a whole number, got {text[:40]!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be at least 1, got {value}')
    return value


def _window(text: str) -> int:
    value = _positive_int(text)
    if value > MAX_WINDOW_REVOLUTIONS:
        raise argparse.ArgumentTypeError(f'must be at most {MAX_WINDOW_REVOLUTIONS}, got {value}')
    return value


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument('bag', help='rosbag2 folder (MCAP or SQLite)')
    p.add_argument('--revolutions', type=_window,
                   default=AnalysisSettings.window_revolutions,
                   help="complete input-shaft revolutions in the LTE source's window, the most "
                        'recent ones (default %(default)s)')
    p.add_argument('--vibration-revolutions', type=_window,
                   default=AnalysisSettings.vibration_window_revolutions,
                   help="complete input-shaft revolutions in the vibration source's window, "
                        'the most recent ones (default %(default)s)')
    p.add_argument('--vibration', default=DEFAULT_VIBRATION,
                   help='TOPIC:CHANNEL for the metrics and demodulation (default %(default)s)')
    p.add_argument('--config', default=None,
                   help='parameter YAML with the gears section, when the bag has no ground truth')
    p.add_argument('--source', choices=SOURCES, default='auto',
                   help='vibration: tachometer + accelerometers (TSA, GMF bands, AM/PM); lte: '
                        'transmission error from the measured encoders; auto: every source '
                        'the bag allows, and whether they agree (default %(default)s)')
    p.add_argument('--recover', action='store_true',
                   help='read an MCAP bag that was never closed (killed recorder, truncated '
                        'copy) up to its last complete chunk')
    p.add_argument('--segment', type=int, default=0, metavar='N',
                   help='stream segment to analyse when the stream restarted inside the bag: '
                        '1 = first, -1 = last (default: the last)')


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``gear-analysis``."""
    parser = argparse.ArgumentParser(prog='gear-analysis', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)
    p = sub.add_parser('diagnose', help='print the verdict per gear or pair')
    _common(p)
    p.add_argument('--json', action='store_true', help='print JSON (schema in docs/analysis.md)')
    p = sub.add_parser('report', help='write PNG figures and index.md')
    _common(p)
    p.add_argument('--output', required=True, help='output folder')
    return parser


def _run(args) -> tuple:
    # Only the topics the analysis uses: a long bag's mesh forces would cost time and memory.
    wanted = {ENCODERS_TOPIC, TRANSMISSION_ERROR_TOPIC, args.vibration.partition(':')[0],
              FALLBACK_VIBRATION.partition(':')[0], ACCELEROMETERS_TOPIC}
    segment = -1 if args.segment == 0 else (args.segment - 1 if args.segment > 0 else
                                             args.segment)
    bag = read_bag(args.bag, topics=wanted, recover=args.recover, segment=segment)
    config = _read_config(args.config) if args.config else None
    signals, geometry = rig_signals_from_bag(bag, vibration=args.vibration, config_yaml=config)
    settings = AnalysisSettings(window_revolutions=args.revolutions,
                                vibration_window_revolutions=args.vibration_revolutions)
    result = diagnose(signals, geometry, source=args.source, settings=settings,
                      keep_products=args.command == 'report')
    truth = truth_fault(bag.ground_truth[-1]) if bag.ground_truth else None
    return bag, signals, geometry, result, truth


#: Largest --config file read [bytes].
MAX_CONFIG_BYTES = 1 << 20


def _read_config(path: str) -> str:
    """Text of a ``--config`` file; AnalysisError (one line) when it is not UTF-8 YAML text."""
    p = Path(path)
    try:
        if not p.is_file():
            raise AnalysisError(f'--config {path}: no such file')
        raw = p.read_bytes()[:MAX_CONFIG_BYTES + 1]
    except OSError as exc:
        raise AnalysisError(f'--config {path}: cannot read it ({exc.strerror})') from None
    if len(raw) > MAX_CONFIG_BYTES or b'\x00' in raw:
        raise AnalysisError(f'--config {path}: not a parameter file (binary or over '
                            f'{MAX_CONFIG_BYTES} bytes)')
    try:
        return raw.decode('utf-8')
    except UnicodeDecodeError:
        raise AnalysisError(f'--config {path}: not UTF-8 text; save it as UTF-8') from None


def bag_notes(bag) -> dict:
    """What the reader did to the bag: recovery, stream segments, dropped re-sent blocks."""
    segs = {t: [[s.first_sample_index, s.end_sample_index] for s in v]
            for t, v in bag.segments.items()}
    n = bag.n_segments
    return {'recovered': bag.recovery,
            'n_segments': n,
            'segment': (bag.segment % n) + 1 if n else None,
            'segments': segs,
            'duplicate_blocks': dict(bag.duplicates)}


def _print_notes(bag) -> None:
    notes = bag_notes(bag)
    if bag.recovery:
        print(f'bag recovered: {bag.recovery}')
    if notes['n_segments'] > 1:
        enc = bag.segments.get(ENCODERS_TOPIC, ())
        starts = ', '.join(f'{s.start_time_s:.4f} s' for s in enc[1:])
        print(f'bag: the stream restarts {notes["n_segments"] - 1} time(s) (segments start at '
              f'{starts or "?"}); analysed segment {notes["segment"]} of '
              f'{notes["n_segments"]} (--segment N picks another)')
    if bag.duplicates:
        print('bag: re-sent duplicate blocks dropped: '
              + ', '.join(f'{t} {n}' for t, n in bag.duplicates.items()))


def _primary(result):
    """The verdict shown first: vibration when it ran (what a CM system has), else the LTE."""
    return result.by_source.get('vibration') or next(iter(result.by_source.values()))


def _print_text(result, truth) -> None:
    for name, d in result.by_source.items():
        print(f'--- source: {name} ({d.source_topic})')
        _print_one(d)
    for name, err in result.errors.items():
        print(f'--- source: {name}: not available: {err}')
    if result.agree is not None:
        print(f'sources agree: {result.agree}')
    if truth is not None:
        print(f'ground truth: {truth}')


def _print_one(d) -> None:
    w = d.window
    print(f'window: {w.revolutions:g} revolutions, samples {w.first_sample_index}+'
          f'{w.n_samples}, t {w.start_time_s:.4f}..{w.end_time_s:.4f} s, gaps {len(w.gaps)}')
    print(f'operating point: {d.output_torque_n_m:g} N m, {d.input_speed_rad_s:g} rad/s')
    for g in d.gears:
        pair = ' (1:1 pair: both gears together)' if g.per_pair else ''
        print(f'{g.target}{pair}: fault = {g.fault}')
        print(f'  index_error: detected = {g.index_error_detected}, '
              f'score = {g.index_error_score:.3f}')
        print(f'  runout:      detected = {g.runout_detected}, score = {g.runout_score:.3f}')
        print('  features: ' + ', '.join(f'{k} = {v:.4g}' for k, v in g.features().items()))
    if d.metrics:
        print(f'metrics ({d.metrics_source}): '
              + ', '.join(f'{k} = {v:.4g}' for k, v in d.metrics.items()))


class _Terminated(BaseException):
    """SIGTERM arrived."""


def _on_sigterm(signum, frame):   # noqa: ARG001 - signal handler signature
    raise _Terminated()


def _one_line(exc: BaseException) -> str:
    return ' '.join(str(exc).split())


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (table in the module docstring)."""
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        args = build_parser().parse_args(argv)
        try:
            bag, signals, geometry, result, truth = _run(args)
        except AnalysisError as exc:
            print(f'gear-analysis: error: {_one_line(exc)}', file=sys.stderr)
            return 2
        if args.command == 'diagnose':
            if args.json:
                # top level: the primary verdict (schema as before); then every source's
                # verdict, the sources that could not run and whether those that did agree
                out = _primary(result).to_dict()
                out.update(result.to_dict())
                out['bag'] = str(args.bag)
                out['bag_notes'] = bag_notes(bag)
                out['ground_truth_fault'] = truth
                print(json.dumps(out, indent=2))
            else:
                _print_notes(bag)
                _print_text(result, truth)
            return 0
        lte = result.by_source.get('lte')
        try:
            page = __import__('gear_analysis.report', fromlist=['write_report']).write_report(
                lte if lte is not None else _primary(result), args.output,
                fs_hz=signals.fs_hz, title=Path(args.bag).name, n_teeth=geometry.n_teeth_1,
                truth=truth, vibration=result.by_source.get('vibration'))
        except OSError as exc:
            print(f'gear-analysis: cannot write the report: {_one_line(exc)}', file=sys.stderr)
            return 1
        _print_notes(bag)
        print(f'wrote {page}')
        return 0
    except KeyboardInterrupt:
        print('gear-analysis: interrupted', file=sys.stderr)
        return 128 + signal.SIGINT
    except _Terminated:
        print('gear-analysis: terminated', file=sys.stderr)
        return 128 + signal.SIGTERM
    except Exception as exc:  # noqa: BLE001 - the promise is one line, never a traceback
        if os.environ.get('GEAR_ANALYSIS_DEBUG'):
            raise
        print(f'gear-analysis: internal error: {type(exc).__name__}: {_one_line(exc)} (please '
              'report it; GEAR_ANALYSIS_DEBUG=1 shows the traceback)', file=sys.stderr)
        return 4
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == '__main__':
    sys.exit(main())
