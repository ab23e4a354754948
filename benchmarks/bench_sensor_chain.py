"""Cost of the measured sensor chain inside ``RigStepper.advance`` (Table 1 rig, 1 s blocks).

Times ``advance(75000)`` (integration + chain), then the chain's parts on the same block: the
accelerometer DAQ chain (8 axes), the encoders (3 discs), the tachometers and the whole
``MeasurementChain.apply``; and, as the baseline of the same run, the housing-only accelerometer
path that the stepper used before (``HousingAccelerometers.process``, biquad + noise). Minimum of
3-5 repeats. Run::

    nice -n 10 .venv/bin/python benchmarks/bench_sensor_chain.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / p) for p in ('gear_sim', 'gear_rig')]

from gear_rig.contract import channels  # noqa: E402
from gear_sim.dynamics.measurement import FORCE_XY_COLUMNS  # noqa: E402
from gear_sim.dynamics.sensors import HousingAccelerometers  # noqa: E402
from gear_sim.dynamics.stepper import RigStepper  # noqa: E402
from gear_sim.params import load_config  # noqa: E402

N = 75000


def _best(fn, repeats: int = 5) -> float:
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> int:
    cfg = load_config(ROOT / 'config' / 'table1_rig.yaml')
    st = RigStepper(cfg)
    st.advance(750)                                   # JIT and start-up out of the way
    blocks = []
    adv = _best(lambda: blocks.append(st.advance(N)), 3)
    b = blocks[-1]
    enc = b.signals[channels.TRUTH_ENCODERS_TOPIC].data
    te = b.signals[channels.TRANSMISSION_ERROR_TOPIC].data
    bear = b.signals[channels.BEARING_FORCES_TOPIC].data
    mesh = b.signals[channels.MESH_FORCES_TOPIC].data
    ch = st.measurement
    old = HousingAccelerometers(cfg.sensors, st.sample_rate_hz, 8, 1)
    parts = {
        'accelerometer chain': _best(lambda: ch.accelerometers.process(bear)),
        'encoders': _best(lambda: ch.encoders.measure(enc)),
        'tachometers': _best(lambda: ch.tachometers.process(enc, 10**6)),
        'MeasurementChain.apply (all)': _best(lambda: ch.apply(enc, te, bear, mesh, 10**6)),
        'baseline: housing-only path': _best(lambda: old.process(bear,
                                                                 columns=FORCE_XY_COLUMNS)),
    }
    print(f'advance({N}) incl. the chain: {adv * 1e3:.1f} ms = {adv / N * 1e6:.3f} us/sample')
    for name, v in parts.items():
        print(f'  {name}: {v * 1e3:.2f} ms = {v / N * 1e6:.3f} us/sample '
              f'({100 * v / adv:.1f} % of advance)')
    extra = parts['MeasurementChain.apply (all)'] - parts['baseline: housing-only path']
    print(f'chain beyond the former housing path: {extra / N * 1e6:.3f} us/sample')
    return 0


if __name__ == '__main__':
    sys.exit(main())
