"""Topic and channel names of the rig, with their SI units: fixed project-wide.

Every sampled topic carries ``gear_msgs/SignalBlock`` blocks whose ``channel_names`` and ``units``
are these lists, in this order. The mesh-force topic has one channel per potential-contact slot
(``drive_0`` ... ``drive_{n-1}``, ``back_0`` ... ``back_{n-1}``); ``n`` = :func:`mesh_slot_count`
follows from the tabulated engagement (3 for a contact ratio below 2 with margins); a slot
follows one tooth pair through the mesh and is reused ``n`` mesh periods later.

Encoders (``/gear_rig/encoders``): unwrapped absolute angles, counter-clockwise positive, seen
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

ENCODERS_TOPIC = '/gear_rig/encoders'
TRANSMISSION_ERROR_TOPIC = '/gear_rig/transmission_error'
BEARING_FORCES_TOPIC = '/gear_rig/bearing_forces'
MESH_FORCES_TOPIC = '/gear_rig/mesh_forces'
ACCELEROMETERS_TOPIC = '/gear_rig/accelerometers'
GROUND_TRUTH_TOPIC = '/gear_rig/ground_truth'
TRUTH_ENCODERS_TOPIC = '/gear_rig/truth/encoders'
#: the exact LTE is model truth (a measured TE comes from the two encoders)
TRUTH_TRANSMISSION_ERROR_TOPIC = TRANSMISSION_ERROR_TOPIC
#: once-per-revolution tachometer of each shaft (gear_msgs/TachPulses)
TACHOMETER_TOPICS = {'input': '/gear_rig/tachometer/input',
                     'output': '/gear_rig/tachometer/output'}
CLOCK_TOPIC = '/clock'

#: the topics that carry gear_msgs/SignalBlock, in publication order
BLOCK_TOPICS = (ENCODERS_TOPIC, TRANSMISSION_ERROR_TOPIC, BEARING_FORCES_TOPIC,
                MESH_FORCES_TOPIC, ACCELEROMETERS_TOPIC, TRUTH_ENCODERS_TOPIC)

SIGNAL_BLOCK_TYPE = 'gear_msgs/msg/SignalBlock'
GROUND_TRUTH_TYPE = 'gear_msgs/msg/GroundTruth'
TACH_PULSES_TYPE = 'gear_msgs/msg/TachPulses'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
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
    """Channel names of ``/gear_rig/mesh_forces`` for ``n_slots`` slots per flank side."""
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
