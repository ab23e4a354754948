"""``gear-analysis``: offline diagnosis of a rig recording (rosbag2 bag).

``gear-analysis diagnose BAG [--json]`` prints the verdict per gear or pair; ``gear-analysis
report BAG --output DIR`` writes PNG figures and ``index.md``. Both run
:func:`gear_analysis.diagnosis.pipeline.analyze`, the call the live node makes. The JSON schema is
in
README.md. Exit status: 0 on success, 2 on bad input (a clear message on stderr).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gear_analysis.io.bag_reader import ACCELEROMETERS_TOPIC
from gear_analysis.io.bag_reader import DEFAULT_VIBRATION, ENCODERS_TOPIC, FALLBACK_VIBRATION
from gear_analysis.io.bag_reader import TRANSMISSION_ERROR_TOPIC, read_bag, rig_signals_from_bag
from gear_analysis.io.bag_reader import truth_fault
from gear_analysis.errors import AnalysisError
from gear_analysis.diagnosis.pipeline import AnalysisSettings
from gear_analysis.diagnosis.sources import SOURCES, diagnose


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument('bag', help='rosbag2 folder (MCAP or SQLite)')
    p.add_argument('--revolutions', type=int, default=AnalysisSettings.window_revolutions,
                   help='complete input-shaft revolutions in the window, the most recent ones '
                        '(default %(default)s)')
    p.add_argument('--vibration', default=DEFAULT_VIBRATION,
                   help='TOPIC:CHANNEL for the metrics and demodulation (default %(default)s)')
    p.add_argument('--config', default=None,
                   help='parameter YAML with the gears section, when the bag has no ground truth')
    p.add_argument('--source', choices=SOURCES, default='auto',
                   help='vibration: tachometer + accelerometers (TSA, GMF bands, AM/PM); lte: '
                        'transmission error from the measured encoders; auto: every source '
                        'the bag allows, and whether they agree (default %(default)s)')


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``gear-analysis``."""
    parser = argparse.ArgumentParser(prog='gear-analysis', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)
    p = sub.add_parser('diagnose', help='print the verdict per gear or pair')
    _common(p)
    p.add_argument('--json', action='store_true', help='print JSON (schema in README.md)')
    p = sub.add_parser('report', help='write PNG figures and index.md')
    _common(p)
    p.add_argument('--output', required=True, help='output folder')
    return parser


def _run(args) -> tuple:
    # Only the topics the analysis uses: a long bag's mesh forces would cost time and memory.
    wanted = {ENCODERS_TOPIC, TRANSMISSION_ERROR_TOPIC, args.vibration.partition(':')[0],
              FALLBACK_VIBRATION.partition(':')[0], ACCELEROMETERS_TOPIC}
    bag = read_bag(args.bag, topics=wanted)
    config = Path(args.config).read_text() if args.config else None
    signals, geometry = rig_signals_from_bag(bag, vibration=args.vibration, config_yaml=config)
    settings = AnalysisSettings(window_revolutions=args.revolutions)
    result = diagnose(signals, geometry, source=args.source, settings=settings,
                      keep_products=args.command == 'report')
    truth = truth_fault(bag.ground_truth[-1]) if bag.ground_truth else None
    return bag, signals, geometry, result, truth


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


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        bag, signals, geometry, result, truth = _run(args)
    except AnalysisError as exc:
        print(f'gear-analysis: error: {exc}', file=sys.stderr)
        return 2
    if args.command == 'diagnose':
        if args.json:
            # top level: the primary verdict (schema as before); then every source's verdict,
            # the sources that could not run and whether those that did agree
            out = _primary(result).to_dict()
            out.update(result.to_dict())
            out['bag'] = str(args.bag)
            out['ground_truth_fault'] = truth
            print(json.dumps(out, indent=2))
        else:
            _print_text(result, truth)
        return 0
    report = __import__('gear_analysis.report', fromlist=['write_report'])
    lte = result.by_source.get('lte')
    page = report.write_report(
        lte if lte is not None else _primary(result), args.output, fs_hz=signals.fs_hz,
        title=Path(args.bag).name, n_teeth=geometry.n_teeth_1, truth=truth,
        vibration=result.by_source.get('vibration'))
    print(f'wrote {page}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
