# Node parameters of the live rig, in the standard ROS 2 parameter-file layout:
#   simulator --ros-args --params-file config/rig_nodes.yaml     (ros2 run gear_sim simulator ...)
#   analyzer  --ros-args --params-file config/rig_nodes.yaml     (ros2 run gear_analysis analyzer ...)
# The rig itself (geometry, bearings, faults, operating point) is the file named by config_file,
# read by gear_sim.params.load_config (strict, with extends: overlays). Paths are relative to the
# working directory. See docs/live_rig.md for every parameter, its unit and its range.
gear_simulator:
  ros__parameters:
    config_file: config/scenarios/index_error_gear1.yaml
    overrides: ['operating.output_torque_n_m=20.0']   # key=value, dotted keys of the rig file
    torque: 20.0               # [N m] live
    speed: -104.71975511965977 # [rad/s] live (1000 rpm, clockwise); same sign only
    real_time_factor: 1.0      # [1] 1 = wall clock, > 1 faster, 0 = as fast as possible
    block_size: 750            # [samples] per block and topic (10 ms at 75 kHz)
    ground_truth_period_s: 1.0 # [s] simulated time between ground-truth repeats
    duration_s: 0.0            # [s] simulated time after which streaming stops (0 = never)
    start_paused: false
    scenario: index_error_gear1
gear_analyzer:
  ros__parameters:
    window_revolutions: 8      # [1] complete input-shaft revolutions per verdict
    hop_revolutions: 0.0       # [1] between verdicts (0 = window_revolutions)
    settle_s: 0.1              # [s] skipped after an operating-point change or a restart
    vibration_topic: /gear_rig/bearing_forces
    vibration_channel: 1b1_loa
