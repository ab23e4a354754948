"""Lane-batched integration: several parameter sets advanced in lock-step by one Numba kernel.

Two kernels. ``ode3`` lanes (the default integrator) run on the lane-major kernel of
:mod:`gear_sim.dynamics.lanes` (:func:`gear_sim.dynamics.lanes.advance_ode3`): the state of
every lane in lane-major rows and each phase of a step a loop over the lanes innermost, so that
LLVM vectorises across lanes. The Verlet methods run on :func:`_advance_lanes`: the per-sample
structure of :func:`gear_sim.dynamics.integrator._advance` (check and record every output
sample, then the sub-steps) with a loop over the lanes as the innermost loop around each call of
the integrator's per-lane functions (:func:`gear_sim.dynamics.integrator.begin_separate` and
:func:`gear_sim.dynamics.integrator.step`), which call the separately compiled steps the
single-run kernel calls too (see the comment above ``integrator.begin_separate``); it also runs
``ode3`` batches narrower than ``lanes.MIN_LANES`` or with a step-averaged mesh reading and,
with ``BatchedStepper(kernel='per_lane')``, any ``ode3`` batch (the benchmark's baseline).
With either,
every lane performs the very operations of a single run in the same order, so its results
equal the single-run kernel's (bit for bit on the same machine; the tests require 1e-12
relative, the final states equal). The lanes share the mesh tables (same gears, torque grid
and direction of rotation) and the simulation settings; everything else (stiffnesses,
dampings, masses, run-out, index errors, operating profile, state) is per lane. A lane that
diverges stops there with its own status; the others go on.

:class:`BatchedStepper` is the streaming API: one :class:`~gear_sim.dynamics.stepper.RigStepper`
per lane keeps each lane's operating point, equilibrium start, measured sensor chain
(:class:`~gear_sim.dynamics.measurement.MeasurementChain`: accelerometer noise stream and filter
states, encoder graduation errors, tachometer pulse counts, all seeded per lane) and ground
truth; ``advance(n)`` replaces their single-run kernel calls by one lane-batched call and
returns one :class:`~gear_sim.dynamics.stepper.RigBlock` (or the lane's
:class:`~gear_sim.dynamics.stepper.SimulationDiverged`) per lane. Each lane's exact outputs go
through that lane's chain once per lane block, by the very call ``RigStepper.advance`` makes
(``RigStepper._measured_block``), so the measured topics, the truth encoders, the ``clipped``
channel and the tachometer pulses equal the single run's, and so does the chain's state.
"""
from __future__ import annotations

import numpy as np

from gear_sim.dynamics._jit_cache import njit
from gear_sim.dynamics import integrator as it
from gear_sim.dynamics import lanes as lane_major
from gear_sim.dynamics import model as md
from gear_sim.dynamics.stepper import RigStepper, SimulationDiverged, table_torques


@njit(cache=True, inline='always', error_model='numpy')
def _lane_model(km, lane, par, geo, e1, e2):
    """The KernelModel of one lane: its own par, geo and index errors, the shared tables."""
    return md.KernelModel(par[lane], geo[lane], km.torques, km.k_tab, km.gap_tab, km.ang_tab,
                          e1[lane], e2[lane])


@njit(cache=True, inline='always', error_model='numpy')
def _lane_profile(prof, lane):
    """The OperatingProfile of one lane from its packed row (the named tuple's field order)."""
    p = prof[lane]
    return md.OperatingProfile(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8])


@njit(cache=True, inline='always', error_model='numpy')
def _lane_damping(ds, lane, row_start, col, val):
    """The DampingSolve (CSR rows) of one lane from the padded per-lane arrays."""
    return md.DampingSolve(row_start[lane], col[lane], val[lane])


@njit(cache=True, error_model='numpy', _nrt=False)
def _advance_lanes(u, first_sample, fs, n_sub, n_samples, method, km, par, geo, e1, e2, prof,
                   ds, ds_start, ds_col, ds_val, enc, te, bear, mesh, status, work, active,
                   restart, finish):
    """Advance ``L`` lanes by ``n_samples`` output samples (see the module doc).

    The per-sample structure of ``integrator._advance`` with the lane loop innermost around
    each step (:func:`gear_sim.dynamics.integrator.step`). Shapes (``L`` lanes):
    ``u (L, 38)``; ``km`` the KernelModel of lane 0 (its tables are shared); per lane
    ``par (L, N_PAR)``, ``geo (L, N_GEO)``, ``e1 (L, 2, Z1)``, ``e2 (L, 2, Z2)``,
    ``prof (L, 9)`` (OperatingProfile fields), the damping solves ``ds_start (L, 20)``,
    ``ds_col``, ``ds_val (L, max nnz)`` (``ds``: lane 0's, for its type); outputs
    ``enc (L, n, 3)``, ``te (L, n, 2)``, ``bear (L, n, 12)``, ``mesh (L, n, 2 n_slots + 2)``;
    ``status (L, 3)`` as in ``_advance``; ``work (L, *work_shape)``; ``active (L,)``: lanes to
    advance (a lane that fails is set inactive and keeps the state of the failing sample);
    ``restart (L,)``: start the lane's stepping afresh (``integrator.begin``, what a single
    run does where it carries no work) or continue from its ``work`` (the FSAL derivative and
    forces of its last step, the cage-angle reference); ``finish (L,)``: end the lane's block
    (set the prescribed dof from the profile at the end time, as a single run does). A lane
    whose own block spans several calls thus gets the single run's operations exactly.
    """
    n_lanes = u.shape[0]
    h = 1.0 / (fs * n_sub)
    for lane in range(n_lanes):
        status[lane, 0] = it.ST_OK
        if active[lane] and restart[lane]:
            it.begin_separate(first_sample / fs, u[lane],
                              _lane_model(km, lane, par, geo, e1, e2), _lane_profile(prof, lane),
                              work[lane])
    for r in range(n_samples):
        sample = first_sample + r
        for lane in range(n_lanes):
            if not active[lane]:
                continue
            if it.check(u[lane], status[lane], r) != it.ST_OK:
                active[lane] = False
                continue
            bad = it.record(u[lane], _lane_model(km, lane, par, geo, e1, e2), work[lane],
                            enc[lane], te[lane], bear[lane], mesh[lane], r)
            if bad >= 0:
                status[lane, 0] = it.ST_NONFINITE
                status[lane, 1] = r
                status[lane, 2] = -1 - bad
                active[lane] = False
        for j in range(n_sub):
            t = (sample + j / n_sub) / fs
            for lane in range(n_lanes):
                if active[lane]:
                    it.step(method, t, h, u[lane], _lane_model(km, lane, par, geo, e1, e2),
                            _lane_profile(prof, lane),
                            _lane_damping(ds, lane, ds_start, ds_col, ds_val), work[lane])
    t_end = (first_sample + n_samples) / fs
    for lane in range(n_lanes):
        if not active[lane]:
            continue
        if it.check(u[lane], status[lane], n_samples) != it.ST_OK:
            active[lane] = False
            continue
        if not finish[lane]:
            continue
        th, wv, _ = it.input_kinematics(t_end, _lane_profile(prof, lane))
        u[lane, md.PRESCRIBED_DOF] = th
        u[lane, md.N_DOF + md.PRESCRIBED_DOF] = wv


def lane_key(cfg) -> tuple:
    """Cases with equal keys can share a batch: gears, table torques, direction, settings."""
    sim = cfg.simulation
    return (cfg.gears, tuple(table_torques(cfg)), md.speed_sign(cfg.operating.input_speed_rad_s),
            sim.output_sample_rate_hz, sim.substeps_per_sample, sim.block_size_samples,
            sim.integrator, cfg.bearings.n_balls)


class BatchedStepper:
    """Lock-step streaming of several rigs sharing mesh tables (see the module doc).

    Parameters
    ----------
    cfgs : sequence of RigConfig
        One per lane; all with the same :func:`lane_key`.
    mesh_tables : MeshTables, optional
        The shared tables (built from ``cfgs[0]`` if omitted).
    kernel : {'auto', 'lane_major', 'per_lane'}
        Which kernel integrates ``ode3`` lanes: the lane-major
        :func:`gear_sim.dynamics.lanes.advance_ode3` or the per-lane :func:`_advance_lanes`
        (the Verlet methods' kernel, and the benchmark's baseline); ``auto``: the lane-major
        one for batches of :data:`gear_sim.dynamics.lanes.MIN_LANES` lanes or more that all
        read the mesh at points (``simulation.mesh_antialias: point``), where it is the faster
        (below that width its fixed cost per phase outweighs its gain; the step-averaged
        reading runs lane by lane in it, docs/datasets.md "Lane-major kernel"). The results
        are the same.
    """

    def __init__(self, cfgs, *, mesh_tables=None, kernel: str = 'auto') -> None:
        cfgs = list(cfgs)
        if not cfgs:
            raise ValueError('at least one lane is needed')
        keys = {lane_key(c) for c in cfgs}
        if len(keys) != 1:
            raise ValueError('the lanes of a batch must share gears, table torques, direction '
                             'of rotation and simulation settings')
        first = RigStepper(cfgs[0], mesh_tables=mesh_tables)
        self.steppers = [first] + [RigStepper(c, mesh_tables=first._tables) for c in cfgs[1:]]
        self.n_lanes = len(self.steppers)
        self.sample_rate_hz = first.sample_rate_hz
        self.substeps = first.substeps
        self.n_slots = first.n_slots
        self.failed: list[SimulationDiverged | None] = [None] * self.n_lanes
        # per lane: the exact outputs of its block so far (a block spanning several calls)
        self._pending: list[list] = [[] for _ in range(self.n_lanes)]
        self._method = it.integrator_code(cfgs[0].simulation.integrator)
        if kernel not in ('auto', 'lane_major', 'per_lane'):
            raise ValueError(f"kernel must be 'auto', 'lane_major' or 'per_lane', got {kernel!r}")
        if kernel == 'lane_major' and self._method != it.M_ODE3:
            raise ValueError('the lane-major kernel integrates ode3 lanes only')
        point = all(c.simulation.mesh_antialias == 'point' for c in cfgs)
        self._lane_major = self._method == it.M_ODE3 and (
            kernel == 'lane_major' or (kernel == 'auto' and point
                                       and self.n_lanes >= lane_major.MIN_LANES))
        self._work = np.zeros((self.n_lanes,) + it.work_shape(
            self.n_slots, max(c.bearings.n_balls for c in cfgs)))

    @property
    def sample_index(self) -> int:
        """Index of the next sample of the lanes still running (all in lock-step)."""
        running = [s.sample_index for s, f in zip(self.steppers, self.failed) if f is None]
        return running[0] if running else max(s.sample_index for s in self.steppers)

    def advance(self, n_samples: int, *, restart=None, finish=None) -> list:
        """The next ``n_samples`` of every lane.

        Per lane: a RigBlock, its SimulationDiverged (once), then ``None`` once it has failed.
        ``restart`` and ``finish`` (bool per lane, default all true: every call is a block of
        every lane, as ``RigStepper.advance``) let a lane's block span several calls:
        ``restart`` says that the call starts a block of the lane, which it must exactly when
        the lane's previous block is finished. A lane whose block goes on (``finish`` false)
        gets ``None``; the call that finishes it returns the RigBlock of the whole block (from
        the sample where it started), measured in one piece as the single run measures it,
        tachometer pulses included. The integration itself continues across blocks as
        ``RigStepper.advance`` continues it: from the work (FSAL derivative, forces, cage
        reference) the lane's stepper carries, and afresh (``integrator.begin``) only where a
        single run begins afresh, i.e. where the stepper carries none (its first block, after
        ``reset``, a new ``state``, an operating-point change or a failed block).
        """
        n = int(n_samples)
        if n < 1:
            raise ValueError('n_samples must be at least 1.')
        lanes = self.steppers
        models = [s.model for s in lanes]
        m0 = models[0]
        nl = self.n_lanes
        active = np.array([f is None for f in self.failed])
        if not active.any():
            raise RuntimeError('every lane of the batch has failed')
        first = self.sample_index
        restart = np.ones(nl, bool) if restart is None else np.asarray(restart, bool).copy()
        finish = np.ones(nl, bool) if finish is None else np.asarray(finish, bool).copy()
        if restart.shape != (nl,) or finish.shape != (nl,):
            raise ValueError(f'restart and finish need one value per lane ({nl})')
        for lane in np.flatnonzero(active):
            if bool(restart[lane]) == bool(self._pending[lane]):
                raise ValueError(f'lane {lane}: a lane restarts exactly when its previous '
                                 'block is finished')
        # a block start begins the integration afresh only where the single run would (no
        # carried work); elsewhere the lane continues from the work its stepper carries
        begin = restart & np.array([s._work is None for s in lanes])
        for lane in np.flatnonzero(active & restart & ~begin):
            self._work[lane] = lanes[lane]._work
        h = 1.0 / (self.sample_rate_hz * self.substeps)
        u = np.stack([s._u for s in lanes])
        par = np.stack([m.par for m in models])
        prof = np.array([[float(v) for v in s._prof] for s in lanes])
        geo = np.stack([m.geo for m in models])
        e1 = np.stack([m.e1 for m in models])
        e2 = np.stack([m.e2 for m in models])
        solves = [m.damping_solve(h) for m in models]
        nnz = max(d.col.size for d in solves)
        ds_start = np.stack([d.row_start for d in solves])
        ds_col = np.zeros((nl, nnz), dtype=np.int64)
        ds_val = np.zeros((nl, nnz))
        for lane, d in enumerate(solves):
            ds_col[lane, :d.col.size] = d.col
            ds_val[lane, :d.val.size] = d.val
        enc = np.empty((nl, n, it.O_LTE - it.O_TH1))
        te = np.empty((nl, n, it.O_BEAR - it.O_LTE))
        bear = np.empty((nl, n, it.O_MESH - it.O_BEAR))
        mesh = np.empty((nl, n, it.n_outputs(self.n_slots) - it.O_MESH))
        status = np.zeros((nl, 3), dtype=np.int64)
        if self._lane_major:
            lane_major.advance_ode3(u, first, self.sample_rate_hz, self.substeps, n, m0.kernel,
                                    par, geo, e1, e2, prof, enc, te, bear, mesh, status,
                                    self._work, active, begin, finish)
        else:
            _advance_lanes(u, first, self.sample_rate_hz, self.substeps, n, self._method,
                           m0.kernel, par, geo, e1, e2, prof, solves[0], ds_start, ds_col,
                           ds_val, enc, te, bear, mesh, status, self._work, active, begin,
                           finish)
        out = []
        for lane, s in enumerate(lanes):
            if self.failed[lane] is not None:
                out.append(None)
                continue
            if status[lane, 0] != it.ST_OK:
                self._pending[lane] = []
                s._work = None
                try:
                    s._raise(*(int(v) for v in status[lane]))
                except SimulationDiverged as exc:
                    self.failed[lane] = exc
                out.append(self.failed[lane])
                continue
            out.append(self._finish(s, u[lane], enc[lane], te[lane], bear[lane], mesh[lane],
                                    first, n, lane, bool(finish[lane])))
        return out

    def fail(self, lane: int, exc: BaseException) -> None:
        """Stop a lane from outside (its bag failed): it is skipped from the next call on."""
        self.failed[lane] = self.failed[lane] or exc
        self._pending[lane] = []

    def _finish(self, s: RigStepper, u, enc, te, bear, mesh, first: int, n: int, lane: int,
                finish: bool):
        """Move the lane's stepper on by ``n`` samples; its RigBlock once its block is done.

        The block's exact outputs (all its pieces) go through the lane's measured sensor chain
        in the one call ``RigStepper.advance`` makes (``RigStepper._measured_block``).
        """
        s._u = u.copy()
        s._sample = first + n
        s._work = self._work[lane].copy()          # the carry at that state, as a single run's
        self._pending[lane].append((first, enc, te, bear, mesh))
        if not finish:
            return None
        pieces, self._pending[lane] = self._pending[lane], []
        start = pieces[0][0]
        outs = [np.concatenate([p[k] for p in pieces]) if len(pieces) > 1 else pieces[0][k]
                for k in range(1, 5)]
        try:
            return s._measured_block(start, *outs)
        except SimulationDiverged as exc:
            self.failed[lane] = exc
            s._work = None
            return exc


def simulate_lanes_to_bags(cases, paths, duration_s: float, *, options=None,
                           mesh_tables=None) -> list[dict]:
    """Simulate sweep cases as the lanes of one batch, each into its own bag.

    Each lane follows its own operating profile. The batch advances to the union of the lanes'
    block boundaries (:func:`gear_sim.dynamics.profiles.schedule`); a lane starts and
    finishes its blocks only at its own boundaries, continues its integration across them as
    a single run does (afresh only at its first block and after its profile's events) and gets
    its own blocks back whole (measured in one piece: :meth:`BatchedStepper.advance`), so each
    bag holds exactly the
    messages (signal blocks, truth encoders, tachometer pulses) and samples of the single
    run. Bags are written to ``.partial/<name>`` and renamed when complete; a lane that
    diverges or fails is reported with its reason (and its partial bag removed) while the
    others go on.

    Returns
    -------
    list of dict
        Per case: ``case_id``, ``status`` (``done``/``failed``), ``error``, ``n_messages``,
        ``bag_bytes``, ``sim_s``.
    """
    import os
    import shutil

    from gear_sim.dynamics.profiles import apply_event, schedule
    from gear_sim.io.bag_writer import RigBagWriter
    from gear_sim.io.simulate_bag import PROFILE_KEY, partial_path

    batch = BatchedStepper([c.cfg for c in cases], mesh_tables=mesh_tables)
    fs = batch.sample_rate_hz
    block = cases[0].cfg.simulation.block_size_samples
    n_total = int(round(duration_s * fs))
    writers, errors = [], [None] * len(cases)
    # per lane: {sample: [events]} and the ends of its blocks
    plans = []
    for c in cases:
        events, ends, at = {}, [], 0
        for kind, item in schedule(c.profile, n_total, block, fs):
            if kind == 'event':
                events.setdefault(at, []).append(item)
            else:
                at += item
                ends.append(at)
        plans.append((events, ends))
    cuts = sorted({e for _, ends in plans for e in ends})
    for lane, (c, path) in enumerate(zip(cases, paths)):
        batch.steppers[lane].scenario = c.case_id
        tmp = partial_path(path)
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.parent.mkdir(parents=True, exist_ok=True)
        w = RigBagWriter(tmp, options=options, custom_data={PROFILE_KEY: c.profile.to_yaml()})
        w.open()
        w.write_ground_truth(batch.steppers[lane].ground_truth())
        writers.append(w)

    def fail(lane: int, exc: BaseException) -> None:
        errors[lane] = f'{type(exc).__name__}: {exc}'
        batch.fail(lane, exc)

    done = 0
    starts = [{0} | set(ends[:-1]) for _, ends in plans]
    for cut in cuts:
        if all(e is not None for e in errors):
            break
        for lane, (events, _) in enumerate(plans):
            for ev in events.get(done, ()) if errors[lane] is None else ():
                try:
                    apply_event(batch.steppers[lane], ev)
                    writers[lane].write_ground_truth(batch.steppers[lane].ground_truth())
                except Exception as exc:     # noqa: BLE001 - that lane fails, others go on
                    fail(lane, exc)
        if all(e is not None for e in errors):
            break
        blocks = batch.advance(cut - done, restart=[done in st for st in starts],
                               finish=[cut in ends for _, ends in plans])
        done = cut
        for lane, blk in enumerate(blocks):
            if errors[lane] is not None:
                continue
            if isinstance(blk, BaseException):
                fail(lane, blk)
                continue
            if blk is None:                        # the lane's own block goes on
                continue
            try:
                writers[lane].write_block(blk)
            except Exception as exc:             # noqa: BLE001 - that lane fails, others go on
                fail(lane, exc)
    results = []
    for lane, (c, path, w) in enumerate(zip(cases, paths, writers)):
        w.close()
        tmp = partial_path(path)
        if errors[lane] is None:
            os.replace(tmp, path)
            size = sum(f.stat().st_size for f in path.rglob('*') if f.is_file())
            results.append(dict(case_id=c.case_id, status='done', error=None,
                                n_messages=w.n_messages, bag_bytes=size, sim_s=duration_s))
        else:
            shutil.rmtree(tmp, ignore_errors=True)
            results.append(dict(case_id=c.case_id, status='failed', error=errors[lane],
                                n_messages=0, bag_bytes=0, sim_s=0.0))
    try:
        partial_path(paths[0]).parent.rmdir()
    except OSError:
        pass
    return results
