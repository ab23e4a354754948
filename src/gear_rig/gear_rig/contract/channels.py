"""Topic and channel names of the rig, with their SI units: fixed project-wide.

Every sampled topic carries ``gear_msgs/SignalBlock`` blocks whose ``channel_names`` and ``units``
are these lists, in this order. The mesh-force topic has one channel per potential-contact slot
(``drive_0`` ... ``drive_{n-1}``, ``back_0`` ... ``back_{n-1}``); ``n`` = :func:`mesh_slot_count`
follows from the tabulated engagement (3 for a contact ratio below 2 with margins); a slot
follows one tooth pair through the mesh and is reused ``n`` mesh periods later.

Encoders (``gear_rig/encoders``): unwrapped absolute angles, counter-clockwise positive, seen
from the same side for both shafts, zero when tooth 1 of both gears meets at the pitch point:

* ``theta_1``: gear 1 (on its hub, i.e. the gear body dof ``theta_1R1``),
* ``theta_2``: gear 2 (``theta_2R1``; it turns opposite to gear 1, so it decreases when
  ``theta_1`` increases),
* ``theta_out``: the output inertia.

Transmission error (eq. 5 with gear 1's angle counted counter-clockwise and gear 2's clockwise,
whatever the direction of rotation):
``lte = theta_1 + (Z2 / Z1) theta_2`` [rad], ``lte_loa = r_b1 theta_1 + r_b2 theta_2`` [m].
Positive when gear 1 leads gear 2 counter-clockwise, so a loaded mesh gives a negative LTE in a
clockwise run (the Table 1 default). Unlike the quasi-static results of
:mod:`gear_sim.mesh.quasistatic`, which count both angles in the direction of motion (positive LTE
in either direction): multiply by ``sign(input speed)`` to compare.

Bearing forces: force of the bearing on its housing [N], x, y and ``loa`` = the component along
the nominal drive line of action ``(sin alpha_w, s cos alpha_w)``, ``s`` = sign of the input speed.
Accelerometers: housing acceleration [m/s^2] per axis, as a DAQ records it (housing response,
anti-alias low-pass, noise, range and ADC: :mod:`gear_sim.dynamics.measurement`); the extra
channel ``clipped`` holds a bit mask per sample, bit ``c`` set when channel ``c`` clipped.

Measurements versus model truth: a real rig has ``/gear_rig/encoders`` (measured: x4 quadrature
counts with graduation error and disc eccentricity), ``/gear_rig/accelerometers`` (measured) and
the tachometers ``/gear_rig/tachometer/input`` and ``/gear_rig/tachometer/output``
(``gear_msgs/TachPulses``, once-per-revolution pulse times). Model truth, which no real rig
measures: ``/gear_rig/truth/encoders`` (the exact angles, same channels as the encoders),
``/gear_rig/transmission_error`` (the exact LTE; :data:`TRUTH_TRANSMISSION_ERROR_TOPIC`),
``/gear_rig/bearing_forces`` and ``/gear_rig/mesh_forces``.
"""
from __future__ import annotations

# -- Topic names -------------------------------------------------------------------------------
# Each name is written once, here, RELATIVE (no leading slash): a node resolves it in its own
# namespace, so ``--ros-args -r __ns:=/rig2`` (or the launch file's ``namespace``) moves a whole
# rig to ``/rig2/gear_rig/...`` and two rigs run side by side in one domain, and ``-r`` remaps
# work as for any ROS 2 node. The clock is relative too: the simulator of a rig in ``/rig2``
# publishes ``/rig2/clock``, so two rigs never interleave two simulated times on ``/clock``
# (a node that wants that rig's time remaps ``/clock:=/rig2/clock``). In the root namespace
# every name resolves to what it always was (``/gear_rig/encoders``, ``/clock``).
ENCODERS = 'gear_rig/encoders'
TRANSMISSION_ERROR = 'gear_rig/transmission_error'
BEARING_FORCES = 'gear_rig/bearing_forces'
MESH_FORCES = 'gear_rig/mesh_forces'
ACCELEROMETERS = 'gear_rig/accelerometers'
GROUND_TRUTH = 'gear_rig/ground_truth'
DIAGNOSIS = 'gear_rig/diagnosis'
CLOCK = 'clock'
#: model truth: the exact shaft angles (the encoders topic carries the MEASURED ones)
TRUTH_ENCODERS = 'gear_rig/truth/encoders'
#: once-per-revolution tachometer of each shaft (gear_msgs/TachPulses)
TACHOMETERS = {'input': 'gear_rig/tachometer/input', 'output': 'gear_rig/tachometer/output'}
#: the one absolute name: ROS 2 convention, every node of the graph reports on /diagnostics and
#: a status is told apart by its name (``'<namespace/node>: <part>'``)
DIAGNOSTICS_TOPIC = '/diagnostics'


def resolve(name: str, namespace: str = '/') -> str:
    """Fully qualified name of a relative topic ``name`` in ``namespace`` (as rcl resolves it).

    >>> resolve(ENCODERS, '/rig2')
    '/rig2/gear_rig/encoders'
    """
    if name.startswith('/'):
        return name
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{ns}/{name}'


#: the names as they appear in a bag recorded in the root namespace (what offline tools read)
ENCODERS_TOPIC = resolve(ENCODERS)
TRANSMISSION_ERROR_TOPIC = resolve(TRANSMISSION_ERROR)
BEARING_FORCES_TOPIC = resolve(BEARING_FORCES)
MESH_FORCES_TOPIC = resolve(MESH_FORCES)
ACCELEROMETERS_TOPIC = resolve(ACCELEROMETERS)
GROUND_TRUTH_TOPIC = resolve(GROUND_TRUTH)
DIAGNOSIS_TOPIC = resolve(DIAGNOSIS)
CLOCK_TOPIC = resolve(CLOCK)
TRUTH_ENCODERS_TOPIC = resolve(TRUTH_ENCODERS)
#: the exact LTE is model truth (a measured TE comes from the two encoders)
TRUTH_TRANSMISSION_ERROR_TOPIC = TRANSMISSION_ERROR_TOPIC
TACHOMETER_TOPICS = {shaft: resolve(name) for shaft, name in TACHOMETERS.items()}

#: the topics that carry gear_msgs/SignalBlock, in publication order (root namespace)
BLOCK_TOPICS = (ENCODERS_TOPIC, TRANSMISSION_ERROR_TOPIC, BEARING_FORCES_TOPIC,
                MESH_FORCES_TOPIC, ACCELEROMETERS_TOPIC, TRUTH_ENCODERS_TOPIC)
#: the same, relative (what the nodes publish and subscribe)
BLOCK_NAMES = (ENCODERS, TRANSMISSION_ERROR, BEARING_FORCES, MESH_FORCES, ACCELEROMETERS,
               TRUTH_ENCODERS)


def rig_topic_types(namespace: str = '/') -> dict[str, str]:
    """Every topic of a rig in ``namespace`` and its message type (what a recorder records)."""
    topics = {resolve(name, namespace): SIGNAL_BLOCK_TYPE for name in BLOCK_NAMES}
    topics.update({resolve(name, namespace): TACH_PULSES_TYPE for name in TACHOMETERS.values()})
    topics[resolve(GROUND_TRUTH, namespace)] = GROUND_TRUTH_TYPE
    topics[resolve(CLOCK, namespace)] = CLOCK_TYPE
    topics[resolve(DIAGNOSIS, namespace)] = DIAGNOSIS_TYPE
    topics[DIAGNOSTICS_TOPIC] = DIAGNOSTICS_TYPE
    return topics


def latched_names() -> frozenset[str]:
    """Relative names of the topics published TRANSIENT_LOCAL (subscribe them so too)."""
    return frozenset({GROUND_TRUTH})


SIGNAL_BLOCK_TYPE = 'gear_msgs/msg/SignalBlock'
GROUND_TRUTH_TYPE = 'gear_msgs/msg/GroundTruth'
TACH_PULSES_TYPE = 'gear_msgs/msg/TachPulses'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
DIAGNOSIS_TYPE = 'gear_msgs/msg/Diagnosis'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
#: message type of each topic not in BLOCK_TOPICS that has no ``X_TYPE`` constant of its own
#: (read by scripts/gen_docs_tables.py for the README's topics table)
TOPIC_TYPES = {topic: TACH_PULSES_TYPE for topic in TACHOMETER_TOPICS.values()}

BEARINGS = ('1b1', '1b2', '2b1', '2b2')

ENCODER_CHANNELS = ('theta_1', 'theta_2', 'theta_out')
ENCODER_UNITS = ('rad', 'rad', 'rad')
TRANSMISSION_ERROR_CHANNELS = ('lte', 'lte_loa')
TRANSMISSION_ERROR_UNITS = ('rad', 'm')
BEARING_FORCE_CHANNELS = tuple(f'{b}_{c}' for b in BEARINGS for c in ('x', 'y', 'loa'))
BEARING_FORCE_UNITS = ('N',) * len(BEARING_FORCE_CHANNELS)
ACCELEROMETER_CHANNELS = tuple(f'{b}_{c}' for b in BEARINGS for c in ('x', 'y')) + ('clipped',)
ACCELEROMETER_UNITS = ('m/s^2',) * (len(ACCELEROMETER_CHANNELS) - 1) + ('1',)


def mesh_force_channels(n_slots: int) -> tuple[str, ...]:
    """Channel names of ``gear_rig/mesh_forces`` for ``n_slots`` slots per flank side."""
    drive = tuple(f'drive_{j}' for j in range(n_slots))
    back = tuple(f'back_{j}' for j in range(n_slots))
    return drive + back + ('pressure_angle', 'total')


def mesh_force_units(n_slots: int) -> tuple[str, ...]:
    """Units of :func:`mesh_force_channels`: N per slot, rad, N."""
    return ('N',) * (2 * n_slots) + ('rad', 'N')


def topic_channels(n_slots: int) -> dict[str, tuple[tuple[str, ...], tuple[str, ...]]]:
    """``{topic: (channel_names, units)}`` of every block topic."""
    return {
        ENCODERS_TOPIC: (ENCODER_CHANNELS, ENCODER_UNITS),
        TRANSMISSION_ERROR_TOPIC: (TRANSMISSION_ERROR_CHANNELS, TRANSMISSION_ERROR_UNITS),
        BEARING_FORCES_TOPIC: (BEARING_FORCE_CHANNELS, BEARING_FORCE_UNITS),
        MESH_FORCES_TOPIC: (mesh_force_channels(n_slots), mesh_force_units(n_slots)),
        ACCELEROMETERS_TOPIC: (ACCELEROMETER_CHANNELS, ACCELEROMETER_UNITS),
        TRUTH_ENCODERS_TOPIC: (ENCODER_CHANNELS, ENCODER_UNITS),
    }
