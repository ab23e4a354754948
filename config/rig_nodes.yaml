# Node parameters of the live rig, in the standard ROS 2 parameter-file layout:
#   ros2 run gear_sim simulator --ros-args --params-file config/rig_nodes.yaml
#   ros2 run gear_analysis analyzer --ros-args --params-file config/rig_nodes.yaml
# (here: python -m gear_sim.ros.simulator_node ..., or gear-rig run, or the launch file).
# Keys are /**/NODE, so the file applies in any namespace (-r __ns:=/rig2).
# The rig itself (geometry, bearings, faults, operating point) is the file named by config_file,
# read strictly by gear_sim.params.load_config. A relative path is found from any working
# directory: as given, then in the gear_rig package share (config/ is installed there).
# Parameters that are a quantity of the rig file carry its dotted name (operating.*,
# simulation.*); integers are accepted for the double parameters.
# See docs/live_rig.md for every parameter, its unit and its range.
/**/gear_simulator:
  ros__parameters:
    config_file: config/scenarios/index_error_gear1.yaml
    overrides: ['operating.output_torque_n_m=20.0']   # key=value, dotted keys of the rig file
    operating:
      output_torque_n_m: 20.0                # [N m] live, [0, 1000]
      input_speed_rad_s: -104.71975511965977 # [rad/s] live (1000 rpm, clockwise); same sign only
    simulation:
      block_size_samples: 2250               # [samples] live, per block and topic (30 ms at 75 kHz; docs/live_rig.md, "Block size")
    real_time_factor: 1.0      # [1] 1 = wall clock, > 1 faster, 0 = as fast as possible
    ground_truth_period_s: 1.0 # [s] simulated time between ground-truth repeats
    duration_s: 0.0            # [s] simulated time after which streaming stops (0 = never)
    start_paused: false
    scenario: index_error_gear1
/**/gear_analyzer:
  ros__parameters:
    window_revolutions: 8      # [1] complete input-shaft revolutions per verdict (LTE window)
    vibration_window_revolutions: 8   # [1] the vibration source's window (offline default 40; 40 live loses data on 2 cores, docs/live_rig.md)
    hop_revolutions: 0.0       # [1] between verdicts (0 = window_revolutions); live
    settle_s: 0.1              # [s] skipped after an operating-point change or a restart; live
    buffer_max_s: 20.0         # [s] most stream time buffered per topic
    vibration_topic: gear_rig/bearing_forces   # relative: follows the namespace
    vibration_channel: 1b1_loa
