"""Confusion matrices per source (vibration; LTE from the measured encoders) of the shipped rules.

Runs ``scripts/make_vibration_dataset.py`` with the shipped constants (no tuning): the labelled
set A (240 gear_sim runs over 28/28, 25/31 and 21/37; its tuning half, then its held-out half)
and the independently seeded set B (120 runs). Goals (issue 9): >= 95 % correct per source on
the held-out half and on set B, no healthy target flagged. Simulating the 360 runs takes about a
minute on two processes; they are cached under ``/tmp/gear_vibration_dataset``. Run::

    nice -n 10 .venv/bin/python benchmarks/bench_diagnosis_sources.py
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'scripts'))

import make_vibration_dataset  # noqa: E402

if __name__ == '__main__':
    sys.exit(make_vibration_dataset.main(
        ['--cases', '240', '--seed', '20261216', '--holdout-seed', '777', '--holdout-cases',
         '120', '--jobs', '2', *sys.argv[1:]]))
