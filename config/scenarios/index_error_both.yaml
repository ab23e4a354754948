# Index error on both gears as in the paper's dynamic runs (section 4): 7 um on gear 1, 5 um on
# gear 2, tooth 10 the reference of both, gear 2 with a 180 deg phase delay.
gear_simulator:
  ros__parameters:
    extends: ../table1_rig.yaml
    faults:
      gear_1:
        index_error_amplitudes_m: [7.0e-6]
        index_error_reference_tooth: 10
      gear_2:
        index_error_amplitudes_m: [5.0e-6]
        index_error_reference_tooth: 10
        index_error_phase_rad: -3.141592653589793
