"""One simulated run straight into a bag: the loop shared by ``gear-sim simulate`` and the sweep.

The bag is written under a temporary folder next to its final path and renamed when complete,
so a bag at the final path is always whole (an interrupted run leaves only
``.partial/<name>``, whose MCAP file already has its final name ``<name>.mcap``).
"""
from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from typing import Callable

from gear_sim.dynamics.profiles import CONSTANT, OperatingProfile, drive
from gear_sim.io.bag_writer import BagOptions, RigBagWriter

PROFILE_KEY = 'gear_rig.profile'        # bag metadata custom_data key of the profile (YAML)


PARTIAL_DIR = '.partial'


def partial_path(path: str | os.PathLike) -> Path:
    """The temporary path of a bag being written: ``.partial/<name>`` in the same folder."""
    path = Path(path)
    return path.parent / PARTIAL_DIR / path.name


def simulate_to_bag(stepper, path: str | os.PathLike, n_total: int, *,
                    profile: OperatingProfile = CONSTANT, options: BagOptions | None = None,
                    progress: Callable[[int], None] | None = None,
                    keep_partial: bool = False) -> dict:
    """Advance ``stepper`` by ``n_total`` samples through ``profile`` and write the bag.

    Parameters
    ----------
    stepper : RigStepper
        At sample 0, at the profile's starting point.
    path : path-like
        Final bag folder (must not exist).
    n_total : int
        Samples to simulate.
    profile : OperatingProfile
        Speed/load schedule (recorded in the bag's ``custom_data`` under :data:`PROFILE_KEY`).
    options : BagOptions, optional
        Topics, float32, compression.
    progress : callable, optional
        Called with the samples done after every block.
    keep_partial : bool
        On an exception, keep the partial bag (renamed to ``path``) instead of deleting it
        (``gear-sim simulate`` keeps the samples before a divergence).

    Returns
    -------
    dict
        ``n_samples``, ``n_messages``, ``wall_s`` (integration and writing) and ``bytes``.
    """
    path = Path(path)
    if path.exists():
        raise FileExistsError(f'{path} exists; choose a new bag path')
    tmp = partial_path(path)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.parent.mkdir(parents=True, exist_ok=True)
    wall0 = time.monotonic()
    done = 0
    bag = RigBagWriter(tmp, options=options, custom_data={PROFILE_KEY: profile.to_yaml()})
    ok = False
    try:
        with bag:
            for kind, item in drive(stepper, profile, n_total,
                                    stepper.cfg.simulation.block_size_samples):
                if kind == 'truth':
                    bag.write_ground_truth(item)
                else:
                    bag.write_block(item)
                    done += item.n_samples
                    if progress is not None:
                        progress(done)
        ok = True
    finally:
        if ok or keep_partial:
            if tmp.exists():
                os.replace(tmp, path)
        elif tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        try:
            tmp.parent.rmdir()           # only when no other bag is being written there
        except OSError:
            pass
    size = sum(f.stat().st_size for f in path.rglob('*') if f.is_file())
    return {'n_samples': done, 'n_messages': bag.n_messages,
            'wall_s': time.monotonic() - wall0, 'bytes': size}
