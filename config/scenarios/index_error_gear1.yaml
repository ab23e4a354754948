# Index error on gear 1: eq. 3 with one harmonic of 7 um, reference tooth 10 (paper, section 3).
gear_simulator:
  ros__parameters:
    extends: ../table1_rig.yaml
    faults:
      gear_1:
        index_error_amplitudes_m: [7.0e-6]
        index_error_reference_tooth: 10
        index_error_phase_rad: 0.0
