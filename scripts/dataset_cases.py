"""What the two labelled-set scripts share: a seeded run-out draw and a case's rig overrides.

Used by ``make_classifier_dataset.py`` and ``make_vibration_dataset.py`` (imported from this
folder: a script's own folder is first on ``sys.path``). A *case* is a JSON-able dict with
``torque_n_m`` [N m], ``speed_rad_s`` [rad/s], ``accelerometer_noise_m_s2`` [m/s^2], ``seed``
and ``faults`` = ``{'gear_1': {key: value}, 'gear_2': {...}}`` (rig-file keys of ``faults.*``).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the rig file every case overrides
RIG_FILE = ROOT / 'config' / 'table1_rig.yaml'


def log_uniform(rng, low: float, high: float) -> float:
    """One draw, uniform in log between ``low`` and ``high``."""
    return float(math.exp(rng.uniform(math.log(low), math.log(high))))


def add_runout(rng, case: dict) -> None:
    """Put a run-out on a random gear of ``case``.

    Eccentricity 2-15 um (log-uniform), any angle; the draws in this order: gear, eccentricity,
    angle (a set drawn before this module existed is drawn again the same).
    """
    gear = f'gear_{int(rng.integers(1, 3))}'
    case['faults'][gear].update({'runout_eccentricity_m': log_uniform(rng, 2e-6, 15e-6),
                                 'runout_angle_rad': float(rng.uniform(0.0, 2 * math.pi))})


def case_overrides(case: dict, first=()) -> list[str]:
    """``key=value`` overrides of :data:`RIG_FILE` for ``case`` (``first`` before the rest)."""
    sets = [*first, f'operating.output_torque_n_m={case["torque_n_m"]}',
            f'operating.input_speed_rad_s={case["speed_rad_s"]}',
            f'sensors.accelerometer_noise_m_s2={case["accelerometer_noise_m_s2"]}',
            f'simulation.seed={case["seed"] % 100000}']
    for gear, fault in case['faults'].items():
        for key, value in fault.items():
            sets.append(f'faults.{gear}.{key}={json.dumps(value)}')
    return sets


def load_case_config(case: dict, first=()):
    """The :class:`gear_sim.params.RigConfig` of ``case``."""
    from gear_sim.params import load_config

    return load_config(RIG_FILE, case_overrides(case, first))
