"""Streaming stepper of the 19-dof rig: the API the live node and the offline command drive.

``RigStepper(cfg)`` takes the mesh tables (``gear_sim.mesh.quasistatic.build_mesh_tables``,
through the on-disk cache of :mod:`gear_sim.mesh.table_cache`) over a grid of torques, the
per-tooth index errors (``gear_sim.faults.tooth_index_errors``), starts from the quasi-static
equilibrium with tooth 1 of both gears at the pitch point, and then
``advance(n)`` returns the next ``n`` samples of every topic as a :class:`RigBlock`.
Operating-point changes take effect between blocks as smooth ramps
(``simulation.ramp_duration_s``, a C1 cubic), the stiffness tables being interpolated in torque,
without a restart. A state that turns non-finite or leaves physical bounds raises
:class:`SimulationDiverged`; nothing non-finite is ever returned. Every kernel call goes to
``RigStepper.kernels``: the ahead-of-time build of :mod:`gear_sim.dynamics._aot` when there is
one for the current source (a start without importing Numba), else the Numba JIT kernels; both
give the same blocks bit for bit.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import yaml

from gear_rig.contract import channels
from gear_sim.dynamics import _aot
from gear_sim.dynamics import integrator as it
from gear_sim.dynamics import model as md
from gear_sim.mesh.tables import MeshTables
from gear_sim.params import SIM_NODE_NAME, RigConfig, config_to_dict
from gear_sim.dynamics.measurement import MeasurementChain

#: output torques [N m] at which the stiffness tables are built (the operating torque is added)
TABLE_TORQUES_N_M = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)


class SimulationDiverged(RuntimeError):
    """The simulated state became non-finite or left its physical bounds.

    Attributes
    ----------
    time_s : float
        Simulated time of the offending sample [s].
    quantity : str
        The offending state variable or output channel.
    """

    def __init__(self, time_s: float, quantity: str, reason: str) -> None:
        super().__init__(f'simulation diverged at t = {time_s:.6f} s: {quantity} {reason}')
        self.time_s = time_s
        self.quantity = quantity


@dataclass(frozen=True)
class Signal:
    """One topic's samples: ``data[i, c]`` is sample ``i`` of channel ``c``."""

    channel_names: tuple[str, ...]
    units: tuple[str, ...]
    data: np.ndarray


@dataclass(frozen=True)
class RigBlock:
    """Consecutive samples of every block topic, from stream sample ``first_sample_index``."""

    first_sample_index: int
    start_time_s: float
    sample_rate_hz: float
    signals: dict[str, Signal]
    #: tachometer pulses of the block (gear_sim.dynamics.measurement.TachBlock per shaft)
    tach: tuple = ()

    @property
    def n_samples(self) -> int:
        """Samples per channel in this block."""
        return next(iter(self.signals.values())).data.shape[0]


@dataclass(frozen=True)
class GearFaultTruth:
    """Mirror of gear_msgs/GearFault (the faults injected on one gear)."""

    gear_index: int
    n_teeth: int
    index_error_amplitudes_m: tuple[float, ...]
    index_error_reference_tooth: int
    index_error_phase_rad: float
    index_error_left_m: tuple[float, ...]
    index_error_right_m: tuple[float, ...]
    runout_eccentricity_m: float
    runout_angle_rad: float


@dataclass(frozen=True)
class GroundTruth:
    """Mirror of gear_msgs/GroundTruth: operating point and injected faults.

    ``stamp_s`` is the simulated time from which it holds (= ``first_sample_index / fs``).
    """

    stamp_s: float
    first_sample_index: int
    scenario: str
    output_torque_n_m: float
    input_speed_rad_s: float
    shaft_frequency_hz: float
    gear_mesh_frequency_hz: float
    gear_faults: tuple[GearFaultTruth, ...]
    config_yaml: str


def _default_tables(cfg: RigConfig, torques: np.ndarray) -> MeshTables:
    from gear_sim.mesh.table_cache import cached_mesh_tables

    return cached_mesh_tables(cfg, torques)


def _default_index_errors(cfg: RigConfig) -> tuple[np.ndarray, ...]:
    from gear_sim.faults import tooth_index_errors

    e1 = tooth_index_errors(cfg.faults.gear_1, cfg.gears.n_teeth_1)
    e2 = tooth_index_errors(cfg.faults.gear_2, cfg.gears.n_teeth_2)
    return (np.asarray(e1[0], float), np.asarray(e1[1], float), np.asarray(e2[0], float),
            np.asarray(e2[1], float))


def table_torques(cfg: RigConfig) -> np.ndarray:
    """Torque grid of the mesh tables: :data:`TABLE_TORQUES_N_M` plus the operating torque."""
    t = set(TABLE_TORQUES_N_M)
    if cfg.operating.output_torque_n_m > 0.0:
        t.add(float(cfg.operating.output_torque_n_m))
    return np.array(sorted(t))


def rigid_rotation_state(model: md.SimModel, theta_in: float, speed: float) -> np.ndarray:
    """State with every angle following a rigid rotation of the input and nothing displaced."""
    z1, z2 = model.geo[md.mf.G_Z1], model.geo[md.mf.G_Z2]
    u = np.zeros(md.N_STATE)
    ratio = -z1 / z2
    for i in md.SHAFT_1_ANGLES:
        u[i] = theta_in
        u[md.N_DOF + i] = speed
    for i in md.SHAFT_2_ANGLES:
        u[i] = ratio * theta_in
        u[md.N_DOF + i] = ratio * speed
    return u


def static_equilibrium(model: md.SimModel, prof: md.OperatingProfile, t_s: float,
                       u0: np.ndarray, *, kernels=None) -> np.ndarray:
    """Quasi-static equilibrium of the free dofs at time ``t_s`` with the velocities of ``u0``.

    Damped Newton solve (:func:`_newton`) of ``f(q) = 0`` for the 18 free dofs, starting from
    ``u0`` moved by an estimate of the load deflections. The estimate puts the mesh at the
    nominal overlap of a fault-free mesh; an index error or a run-out moves the contact by up
    to its amplitude, and from such a start Newton can stall on a contact kink (seen: 21/37,
    35 N m, 14 um eq. 3 index error with 6 um run-out, residual 350 N). Then the start is moved
    along the line of action by :data:`OVERLAP_RETRY_M` in turn; every start that converges
    gives the same equilibrium (to 2e-16 m there). At light loads, where the Hertzian contacts
    barely close and the Jacobian is nearly singular, the solution is then continued down from
    30 N m. ``kernels``: the entry points of :mod:`gear_sim.dynamics._aot` to evaluate on
    (default: the JIT kernels).
    """
    k = _aot.JIT if kernels is None else kernels
    torque = k.load_torque(t_s, prof)
    failure = None
    for shift in (0.0, *OVERLAP_RETRY_M) if torque > 0.0 else (0.0,):
        try:
            return _static_solve(model, prof, t_s, u0, guess=True, kernels=k,
                                 overlap_shift_m=shift)
        except SimulationDiverged as exc:
            failure = failure or exc
    if not 0.0 < torque < 30.0:
        raise failure
    u = u0
    for i, tq in enumerate(np.geomspace(30.0, torque, 12)):
        u = _static_solve(model, prof.with_torque(tq), t_s, u0 if i == 0 else u, guess=i == 0,
                          kernels=k)
    return u


#: shifts of the first guess's mesh overlap along the line of action [m] tried in turn when
#: the nominal guess does not converge (:func:`static_equilibrium`): about the fault
#: amplitudes the rig files allow (micrometres to tens of micrometres)
OVERLAP_RETRY_M = (5e-6, -5e-6, 20e-6, -20e-6)


def _newton(residual, x0: np.ndarray, *, tol: float = 1e-9, max_iter: int = 60,
            h: float = 1e-6):
    """Damped Newton-Raphson with a forward-difference Jacobian and step halving.

    Own solver rather than ``scipy.optimize.root``: importing scipy.optimize costs more start-up
    time than the whole solve. Least-squares steps cope with the singular directions of
    unloaded contacts. Returns ``(x, max |residual|)``.
    """
    x = x0.astype(float).copy()
    r = residual(x)
    norm = float(np.max(np.abs(r)))
    n = x.size
    jac = np.empty((n, n))
    for _ in range(max_iter):
        if norm <= tol:
            break
        for j in range(n):
            xp = x.copy()
            xp[j] += h
            jac[:, j] = (residual(xp) - r) / h
        step = np.linalg.lstsq(jac, -r, rcond=1e-12)[0]
        lam = 1.0
        for _ in range(40):
            xn = x + lam * step
            rn = residual(xn)
            nn = float(np.max(np.abs(rn)))
            if np.isfinite(nn) and nn < norm:
                break
            lam *= 0.5
        else:
            break
        if np.max(np.abs(xn - x)) < 1e-13 and nn >= 0.5 * norm:
            x, r, norm = xn, rn, nn
            break
        x, r, norm = xn, rn, nn
    return x, norm


def _static_solve(model: md.SimModel, prof: md.OperatingProfile, t_s: float, u0: np.ndarray, *,
                  guess: bool, kernels, overlap_shift_m: float = 0.0) -> np.ndarray:
    cfg_s = model.par[md.P_S]
    torque = kernels.load_torque(t_s, prof)
    free = np.array([i for i in range(md.N_DOF) if i != md.PRESCRIBED_DOF])
    scale = np.array([1e-5 if i in md.ANGLE_DOFS else 1e-6 for i in free])
    u = u0.copy()
    # first guess of the load deflections: mesh force F along the drive line, half per bearing
    rb1, rb2 = model.geo[md.mf.G_RB1], model.geo[md.mf.G_RB2]
    alw = model.geo[md.mf.G_ALW]
    if guess and torque > 0.0:
        force = torque / rb2
        tx, ty = math.sin(alw), cfg_s * math.cos(alw)
        kh, clr, nb = model.par[md.P_KH], model.par[md.P_CLR], int(model.par[md.P_NB])
        lo, hi = clr, clr + 1e-3
        for _ in range(200):        # bisection on the bearing deflection carrying F/2
            mid = 0.5 * (lo + hi)
            fx, fy = kernels.bearing_force(mid, 0.0, 0.0, 0.0, 1.0, 0.0, kh, clr, nb, 0.0,
                                    model.par[md.P_COSS], model.par[md.P_SINS])
            if -fx < 0.5 * force:
                lo = mid
            else:
                hi = mid
        r_b = 0.5 * (lo + hi)
        r_g = r_b + 0.25 * force / model.par[md.P_KB]
        for shaft, sgn in ((md.SHAFT_NODES[0], -1.0), (md.SHAFT_NODES[1], 1.0)):
            for node, r in zip(shaft, (r_b, r_g, r_b)):
                u[node] = sgn * r * tx
                u[node + 1] = sgn * r * ty
        kt, kc = model.par[md.P_KT], model.par[md.P_KC]
        t1 = torque * rb1 / rb2
        u[md.TH_1R1] = u[md.TH_1B1] - cfg_s * t1 / kt
        u[md.TH_1B2] = u[md.TH_1R1]
        k_mesh = float(np.max(model.k_tab[0, -1])) if model.k_tab.size else 1e8
        overlap = force / max(k_mesh, 1e6) + overlap_shift_m
        trans = (u[md.X_1R1] - u[md.X_2R1]) * tx + (u[md.Y_1R1] - u[md.Y_2R1]) * ty
        u[md.TH_2R1] = (cfg_s * (overlap - trans) - rb1 * u[md.TH_1R1]) / rb2
        u[md.TH_2B1] = u[md.TH_2R1]
        u[md.TH_2B2] = u[md.TH_2R1] + cfg_s * torque / kt
        u[md.TH_OUT] = u[md.TH_2B2] + cfg_s * torque / kc

    du = np.empty(md.N_STATE)
    km = model.kernel

    def residual(x: np.ndarray) -> np.ndarray:
        uu = u.copy()
        uu[free] = u[free] + x * scale
        kernels.rhs(t_s, uu, du, km, prof)
        return du[md.N_DOF + free] * model.par[md.P_MASS + free] * scale * 1e6

    # The Hertz and mesh contacts make the residual only piecewise smooth: a forward-difference
    # Jacobian straddling a contact's kink can stall the damped Newton (seen: residual 75 N at
    # 28 N m with 13.7 um of run-out, h = 1e-6), so other difference steps get their turn.
    for h in (1e-6, 1e-4, 1e-7):
        x, res = _newton(residual, np.zeros(free.size), h=h)
        if np.all(np.isfinite(x)) and res <= 1e-3:
            break
    if not np.all(np.isfinite(x)) or res > 1e-3:
        raise SimulationDiverged(t_s, 'initial equilibrium', f'not found (residual {res:.3g} N)')
    u[free] = u[free] + x * scale
    return u


class RigStepper:
    """Streams the 19-dof rig block by block.

    Parameters
    ----------
    cfg : RigConfig
        The rig, its faults and the initial operating point.
    mesh_tables : MeshTables, optional
        Tables to use instead of building them from ``cfg`` (tests, parameter studies).
    index_errors : tuple of 4 arrays, optional
        ``(gear1_left, gear1_right, gear2_left, gear2_right)`` [m] instead of those of ``cfg``.
    kernels : optional
        The entry points every kernel call from here goes to: ``_aot.JIT`` (Numba) or an
        ``_aot.AotKernels`` (ahead-of-time build); default :func:`gear_sim.dynamics._aot.kernels`,
        the build for the current source when ``gear-sim build-kernels`` made one, else JIT.
        Both give the same blocks bit for bit.
    """

    def __init__(self, cfg: RigConfig, *, mesh_tables: MeshTables | None = None,
                 index_errors: tuple | None = None, kernels=None) -> None:
        self.cfg = cfg
        #: the kernels' entry points (``kernels.name``: ``'aot'`` or ``'jit'``)
        self.kernels = _aot.kernels() if kernels is None else kernels
        self.sample_rate_hz = float(cfg.simulation.output_sample_rate_hz)
        self.substeps = int(cfg.simulation.substeps_per_sample)
        self.integrator = cfg.simulation.integrator
        it.integrator_code(self.integrator)
        self._tables = mesh_tables if mesh_tables is not None else _default_tables(
            cfg, table_torques(cfg))
        self._errors = (tuple(np.asarray(e, float) for e in index_errors)
                        if index_errors is not None else _default_index_errors(cfg))
        self._models: dict[int, md.SimModel] = {}
        self.n_slots = self._model(1).n_slots
        self._topics = channels.topic_channels(self.n_slots)
        # measured sensor chain (gear_sim.dynamics.measurement): exact outputs -> measured + truth
        self._measure = MeasurementChain(cfg.sensors, self.sample_rate_hz, cfg.simulation.seed,
                                         self.n_slots, kernels=self.kernels)
        self.scenario = ''
        self.reset()

    # ------------------------------------------------------------------ state
    def _model(self, sign: int) -> md.SimModel:
        if sign not in self._models:
            self._models[sign] = md.build_model(self.cfg, self._tables, self._errors, sign=sign)
        return self._models[sign]

    @property
    def sample_index(self) -> int:
        """Index of the next sample :meth:`advance` returns."""
        return self._sample

    @property
    def time_s(self) -> float:
        """Simulated time of the next sample [s]."""
        return self._sample / self.sample_rate_hz

    @property
    def mesh_tables(self) -> MeshTables:
        """The mesh tables in use (the same for every fault and operating point of a rig)."""
        return self._tables

    @property
    def measurement(self) -> MeasurementChain:
        """The measured sensor chain (accelerometers with DAQ, encoders, tachometers)."""
        return self._measure

    @property
    def profile(self) -> md.OperatingProfile:
        """The prescribed speed and load-torque ramps in effect."""
        return self._prof

    @property
    def model(self) -> md.SimModel:
        """The packed model of the current direction of rotation."""
        return self._model(self._sign)

    @property
    def output_torque_n_m(self) -> float:
        """Commanded load torque [N m] (the target of any ramp in progress)."""
        return self._torque

    @property
    def input_speed_rad_s(self) -> float:
        """Commanded input speed [rad/s] (the target of any ramp in progress)."""
        return self._speed

    @property
    def state(self) -> np.ndarray:
        """Copy of the state ``(q, dq/dt)`` at :attr:`time_s`."""
        return self._u.copy()

    @state.setter
    def state(self, u: np.ndarray) -> None:
        """Replace the state ``(q, dq/dt)`` at :attr:`time_s` (e.g. a mode-shape start).

        ValueError unless it has the state's shape and is finite.
        """
        u = np.array(u, dtype=float)
        if u.shape != self._u.shape or not np.all(np.isfinite(u)):
            raise ValueError(f'state must be {self._u.shape} finite values, got shape {u.shape}')
        self._u = u
        self._work = None

    def _start(self, torque: float, speed: float) -> None:
        self._torque = float(torque)
        self._speed = float(speed)
        self._sign = md.speed_sign(speed)
        dur = self.cfg.simulation.ramp_duration_s
        self._prof = md.OperatingProfile.steady(speed, torque, dur)
        self._sample = 0
        model = self.model
        u0 = rigid_rotation_state(model, 0.0, speed)
        self._u = static_equilibrium(model, self._prof, 0.0, u0, kernels=self.kernels)
        if self.integrator == 'verlet_mm' and not model.has_step_stiffness:
            # the modified mass of verlet_mm: the force's stiffness at the first equilibrium
            # (kept for later operating points: it need only approximate theirs)
            model.set_step_stiffness(it.force_stiffness(model, 0.0, self._u, self._prof,
                                                        kernels=self.kernels))
        self._measure.reset()
        self._gt_first_sample = 0
        # the integrator's carry between blocks (FSAL derivative, forces; ``AdvanceResult.work``):
        # none at a fresh start, so the first block begins afresh (``integrator.begin``)
        self._work = None

    def reset(self) -> None:
        """Back to sample 0 at the configured operating point, in quasi-static equilibrium."""
        op = self.cfg.operating
        self._start(op.output_torque_n_m, op.input_speed_rad_s)

    def set_operating_point(self, *, output_torque_n_m: float | None = None,
                            input_speed_rad_s: float | None = None,
                            ramp_duration_s: float | None = None) -> None:
        """Change the load torque and/or input speed from the next sample on.

        The change ramps smoothly over ``simulation.ramp_duration_s`` (or ``ramp_duration_s``
        [s], >= 1e-4: the hook of the operating profiles, :mod:`gear_sim.dynamics.profiles`)
        from the present values.
        At sample 0 (before any :meth:`advance`) it sets the starting point instead (new
        equilibrium). Reversing the direction of rotation needs :meth:`reset` first.

        Raises
        ------
        ValueError
            For a value out of its configured range or a reversal mid-run.
        """
        from gear_sim.params import OperatingParams

        ranges = {f.name: f.metadata['range'] for f in dataclasses.fields(OperatingParams)}
        torque = self._torque if output_torque_n_m is None else float(output_torque_n_m)
        speed = self._speed if input_speed_rad_s is None else float(input_speed_rad_s)
        for name, v in (('output_torque_n_m', torque), ('input_speed_rad_s', speed)):
            lo, hi = ranges[name]
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f'{name} = {v!r} is out of range [{lo:g}, {hi:g}]')
        if self._sample == 0:
            self._start(torque, speed)
            return
        if md.speed_sign(speed) != self._sign and speed != 0.0:
            raise ValueError('reversing the input speed mid-run is not supported; reset() and '
                             'set the new speed before advancing')
        t = self.time_s
        th, w, _ = self.kernels.input_kinematics(t, self._prof)
        tq = self.kernels.load_torque(t, self._prof)
        dur = self.cfg.simulation.ramp_duration_s
        # --- hook of the operating profiles (datasets, issue 10): a per-change ramp duration
        if ramp_duration_s is not None:
            dur = float(ramp_duration_s)
            if not (math.isfinite(dur) and dur >= 1e-4):
                raise ValueError(f'ramp_duration_s = {ramp_duration_s!r} must be >= 1e-4 s')
        # --- end of hook
        self._prof = md.OperatingProfile.ramp(t, th, w, speed, tq, torque, dur)
        self._torque = torque
        self._speed = speed
        self._gt_first_sample = self._sample
        self._work = None       # a new profile: the next block begins afresh

    # ------------------------------------------------------------------ stepping
    def advance(self, n_samples: int) -> RigBlock:
        """Integrate and return the next ``n_samples`` samples of every block topic.

        Raises
        ------
        SimulationDiverged
            If the state becomes non-finite or leaves its bounds; the stepper then stays at the
            sample before the failure, and no data of the failed block is returned.
        """
        n = int(n_samples)
        if n < 1:
            raise ValueError('n_samples must be at least 1.')
        # The blocks of one profile continue the integration (the previous block's ``work``),
        # so they join bit for bit with one long run for every integrator and mesh reading
        # (the step-averaged reading's first derivative of a fresh start reads the point
        # values: a fresh start per block would differ from one long run there).
        res = it.advance(self.model, self._u, self._sample, n, self._prof,
                         sample_rate_hz=self.sample_rate_hz, substeps=self.substeps,
                         integrator=self.integrator, work=self._work, kernels=self.kernels)
        if not res.ok:
            self._work = None
            self._raise(res.status, res.failed_row, res.failed_index)
        first = self._sample
        self._u = res.state
        self._work = res.work
        self._sample += n
        return self._measured_block(first, res.encoders, res.transmission_error,
                                    res.bearing_forces, res.mesh_forces)

    def _measured_block(self, first: int, enc: np.ndarray, te: np.ndarray, bear: np.ndarray,
                        mesh: np.ndarray) -> RigBlock:
        """The RigBlock of one block of exact outputs from stream sample ``first``.

        The one call into the measured sensor chain (exact outputs -> measured + truth topics
        and tachometer pulses); its noise stream, filter states and pulse counts move on by
        the block. Shared by :meth:`advance` and the lane-batched stepper
        (:mod:`gear_sim.dynamics.batched`), which calls it once per lane block, so a lane's
        chain evolves exactly as the single run's.

        Raises
        ------
        SimulationDiverged
            If the accelerometer chain turned non-finite.
        """
        measured = self._measure.apply(enc, te, bear, mesh, first)
        if not measured.finite:
            raise SimulationDiverged(first / self.sample_rate_hz, 'accelerometers',
                                     'non-finite')
        signals = {topic: Signal(*value) for topic, value in measured.signals.items()}
        return RigBlock(first_sample_index=first, start_time_s=first / self.sample_rate_hz,
                        sample_rate_hz=self.sample_rate_hz, signals=signals,
                        tach=measured.tach)

    def _raise(self, code: int, row: int, idx: int) -> None:
        t = (self._sample + row) / self.sample_rate_hz
        if idx >= md.N_DOF:
            name = 'd' + md.DOF_NAMES[idx - md.N_DOF] + '/dt'
        elif idx >= 0:
            name = md.DOF_NAMES[idx]
        else:
            names = (channels.ENCODER_CHANNELS + channels.TRANSMISSION_ERROR_CHANNELS
                     + channels.BEARING_FORCE_CHANNELS
                     + channels.mesh_force_channels(self.n_slots))
            name = f'output {names[-1 - idx]}'
        reason = {it.ST_NONFINITE: 'is not finite',
                  it.ST_DISPLACEMENT: f'exceeds {it.MAX_DISPLACEMENT_M:g} m',
                  it.ST_TWIST: f'twist exceeds {it.MAX_TWIST_RAD:g} rad',
                  it.ST_VELOCITY: f'exceeds {it.MAX_SPEED_M_S:g} m/s'}.get(code, 'failed')
        raise SimulationDiverged(t, name, reason)

    # ------------------------------------------------------------------ ground truth
    def ground_truth(self) -> GroundTruth:
        """Operating point (commanded), injected faults and the full configuration."""
        cfg = self.cfg
        faults = []
        for gi, (fault, z, el, er) in enumerate(
                ((cfg.faults.gear_1, cfg.gears.n_teeth_1, self._errors[0], self._errors[1]),
                 (cfg.faults.gear_2, cfg.gears.n_teeth_2, self._errors[2], self._errors[3])),
                start=1):
            faults.append(GearFaultTruth(
                gear_index=gi, n_teeth=z,
                index_error_amplitudes_m=tuple(fault.index_error_amplitudes_m),
                index_error_reference_tooth=fault.index_error_reference_tooth,
                index_error_phase_rad=fault.index_error_phase_rad,
                index_error_left_m=tuple(float(v) for v in el),
                index_error_right_m=tuple(float(v) for v in er),
                runout_eccentricity_m=fault.runout_eccentricity_m,
                runout_angle_rad=fault.runout_angle_rad))
        # the parameter file's text depends on the configuration and the operating point only;
        # the live node repeats the ground truth every second, and dumping the YAML took
        # 20-35 ms each time (2026-12-17), so the text is kept until either changes (the memo
        # holds the configuration object itself, so an identity test cannot meet a reused id)
        memo = getattr(self, '_gt_text_memo', None)
        if memo is not None and memo[0] is cfg and memo[1] == (self._torque, self._speed):
            text = memo[2]
        else:
            params = config_to_dict(cfg)
            params['operating'] = {'output_torque_n_m': self._torque,
                                   'input_speed_rad_s': self._speed}
            text = yaml.safe_dump({SIM_NODE_NAME: {'ros__parameters': params}}, sort_keys=False)
            self._gt_text_memo = (cfg, (self._torque, self._speed), text)
        f_shaft = abs(self._speed) / (2.0 * math.pi)
        return GroundTruth(
            stamp_s=self._gt_first_sample / self.sample_rate_hz,
            first_sample_index=self._gt_first_sample, scenario=self.scenario,
            output_torque_n_m=self._torque, input_speed_rad_s=self._speed,
            shaft_frequency_hz=f_shaft, gear_mesh_frequency_hz=cfg.gears.n_teeth_1 * f_shaft,
            gear_faults=tuple(faults), config_yaml=text)
