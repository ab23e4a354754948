"""Print one condition metric per fault class of a sweep folder (the data-set reader's example).

::

    python scripts/dataset_metric_table.py SWEEP_DIR [--n-per-rev 512]

For every finished case: the time-synchronous average of the transmission error ``lte`` on the
gear-1 encoder angle (computed order tracking, so a varying speed is handled), its residual
(mesh harmonics and shaft orders 1-2 removed, :func:`gear_analysis.dsp.tsa.decompose`) and the
RMS of that residual [rad]. The table gives count, mean, min and max of the metric per label.
Trains nothing: it only shows how to iterate a data set.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from gear_analysis.dsp.tsa import decompose, tsa
from gear_analysis.errors import AnalysisError
from gear_analysis.io.dataset import open_dataset
from gear_rig.contract.channels import ENCODERS_TOPIC, TRANSMISSION_ERROR_TOPIC


def residual_rms_rad(rec, n_per_rev: int) -> float:
    """RMS of the TSA residual of the LTE of one case [rad]."""
    sig = rec.signals([ENCODERS_TOPIC, TRANSMISSION_ERROR_TOPIC])
    enc, te = sig[ENCODERS_TOPIC], sig[TRANSMISSION_ERROR_TOPIC]
    theta_1 = enc.channel('theta_1')
    res = tsa(te.channel('lte'), theta_1, fs=enc.fs_hz, n_per_rev=n_per_rev)
    z1 = rec.bag().ground_truth[0].gear_faults[0].n_teeth
    return float(np.sqrt(np.mean(decompose(res.average, n_teeth=int(z1)).residual ** 2)))


def main(argv=None) -> int:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('folder', help='sweep folder (gear-sim sweep --output)')
    p.add_argument('--n-per-rev', type=int, default=512, help='TSA samples per revolution')
    args = p.parse_args(argv)
    ds = open_dataset(args.folder)
    per_label: dict[str, list[float]] = {}
    for rec in ds:
        try:
            value = residual_rms_rad(rec, args.n_per_rev)
        except AnalysisError as exc:        # e.g. a case shorter than one revolution
            print(f'{rec.case_id}: skipped ({exc})', file=sys.stderr)
            continue
        per_label.setdefault(rec.label, []).append(value)
    print(f'{"label":<20} {"cases":>5} {"mean":>10} {"min":>10} {"max":>10}   '
          'LTE TSA residual RMS [urad]')
    for label in sorted(per_label):
        v = np.array(per_label[label]) * 1e6
        print(f'{label:<20} {v.size:>5} {v.mean():>10.3f} {v.min():>10.3f} {v.max():>10.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
