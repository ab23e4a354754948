# The reference rig: Table 1 of the paper (../shared/reference/index-runout-paper.md), healthy,
# at 1000 rpm and 20 N m. SI units throughout; every key is required (see README, "Parameters").
# ROS 2 parameter-file layout: the same file serves `gear-sim ...` and the live node.
gear_simulator:
  ros__parameters:
    gears:
      n_teeth_1: 28
      n_teeth_2: 28
      module_m: 3.175e-3
      pressure_angle_rad: 0.3490658503988659    # 20 deg
      face_width_m: 6.35e-3
      youngs_modulus_pa: 210.0e9
      poisson_ratio: 0.3
      rack_addendum_per_module: 1.25
      rack_dedendum_per_module: 1.0
      rack_tip_radius_per_module: 0.25
      gear_tip_radius_per_module: 0.05
      profile_shift_1: 0.0
      profile_shift_2: 0.0
      shaft_radius_m: 0.020
      backlash_m: 1.0e-4                        # not in Table 1: a typical value for m = 3.175 mm
      oil_viscosity_pa_s: 0.004
    bearings:                                   # SKF 209-size deep-groove ball bearing
      n_balls: 9
      ball_diameter_m: 12.7e-3
      outer_race_diameter_m: 77.706e-3
      inner_race_diameter_m: 52.291e-3
      inner_groove_radius_m: 6.6e-3
      outer_groove_radius_m: 6.6e-3
      contact_stiffness_n_per_m1p5: 1.2e10
      contact_angle_rad: 0.0
      housing_damping_n_s_per_m: 200.0          # not in Table 1: about 2 % of critical on the bearing mode
    dynamics:
      gear_mass_kg: 0.7999
      gear_inertia_kg_m2: 4.0e-4
      bearing_mass_kg: 0.245
      bearing_inertia_kg_m2: 8.4e-5             # not in Table 1: m_b r^2 / 2 at the inner raceway
      output_inertia_kg_m2: 3.56e-4
      shaft_bending_stiffness_n_per_m: 6.24e8
      shaft_bending_damping_n_s_per_m: 31.6
      shaft_torsional_stiffness_n_m_per_rad: 4.0e5
      shaft_torsional_damping_n_m_s_per_rad: 0.0
      coupling_stiffness_n_m_per_rad: 4.0e5
      coupling_damping_n_m_s_per_rad: 3.5761
    operating:
      output_torque_n_m: 20.0
      input_speed_rad_s: -104.71975511965977     # 1000 rpm, clockwise as in the paper's section 4
    faults:
      gear_1:
        index_error_amplitudes_m: []
        index_error_reference_tooth: 10
        index_error_phase_rad: 0.0
        index_error_left_table_m: []
        index_error_right_table_m: []
        runout_eccentricity_m: 0.0
        runout_angle_rad: 0.0
      gear_2:
        index_error_amplitudes_m: []
        index_error_reference_tooth: 10
        index_error_phase_rad: 0.0
        index_error_left_table_m: []
        index_error_right_table_m: []
        runout_eccentricity_m: 0.0
        runout_angle_rad: 0.0
    simulation:                                 # numerical choices of the dynamic model (docs/dynamics.md)
      output_sample_rate_hz: 75000.0            # the paper's 75 kHz
      integrator: ode3                          # the paper's solver; verlet: one RHS per step (docs/dynamics.md)
      substeps_per_sample: 1                    # converged: see docs/dynamics.md, "Integration"
      mesh_damping_ratio: 0.05
      mesh_damping_ramp_m: 0.0                  # the damping's rise at contact onset (docs/dynamics.md, "Mesh damping")
      mesh_table_refinement: 8                  # C1 reading of the mesh tables (docs/dynamics.md, "Mesh tables between their nodes")
      mesh_antialias: step_average              # each contact force averaged over the step's mesh angle: no step fold in the vibration (docs/dynamics.md, "Anti-aliased reading"; issue 9, vib11); point: the value at the point
      ramp_duration_s: 0.05
      block_size_samples: 2250                  # 30 ms blocks (10 ms cost the live rig 0.5 core more and lost analyser data on 2 cores: docs/live_rig.md, "Block size")
      seed: 1
    sensors:                                    # housing accelerometers + DAQ, encoders, tachometers (measured chain)
      housing_mass_kg: 2.0
      housing_natural_frequency_hz: 6000.0
      housing_damping_ratio: 0.05
      accelerometer_noise_m_s2: 0.05
      accelerometer_range_m_s2: 4900.0          # +-500 g (an IEPE accelerometer of 10 mV/g)
      adc_bits: 24                              # a delta-sigma DAQ input
      anti_alias_cutoff_per_fs: 0.4             # -3 dB at 30 kHz at 75 kHz
      anti_alias_order: 6
      encoder_lines_per_rev: 10000              # x4: 40000 counts/rev, 157 urad per count
      encoder_graduation_error_rad: 5.0e-6      # about 1 arcsec RMS per line
      encoder_eccentricity_m: 0.1e-6            # a disc centred to 0.1 um on its hub
      encoder_radius_m: 0.025
      tachometer_timer_resolution_s: 12.5e-9    # 80 MHz counter/timer input
      tachometer_mark_angle_rad: 0.0
