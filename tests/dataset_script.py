"""The labelled-set script ``scripts/make_vibration_dataset.py`` loaded as a module, for tests.

Shared by the tests that simulate labelled-set cases through it (``simulate``, ``make_cases``,
``load_case_config``, the tuners). Each call loads a fresh module, so a test may monkeypatch its
attributes without touching another test's copy.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'


def load_dataset_script():
    """A fresh module of ``scripts/make_vibration_dataset.py``.

    The scripts folder is on ``sys.path`` only while the script loads (for its own imports).
    """
    sys.path.insert(0, str(SCRIPTS))
    try:
        spec = importlib.util.spec_from_file_location('make_vibration_dataset',
                                                      SCRIPTS / 'make_vibration_dataset.py')
        mvd = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mvd)
    finally:
        sys.path.remove(str(SCRIPTS))
    return mvd
