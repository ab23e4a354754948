# Demo sweep (docs/_incoming/datasets.md): 16 labelled cases of 1 s each, compact bags.
#   gear-sim sweep config/sweeps/demo.yaml --output sweeps/demo
# Cases: the grid's 8 combinations (index error on gear 1 x run-out on gear 2 x two loads),
# then 8 seeded draws of both fault sizes. Each case gets its own sensor-noise seed.
base: ../table1_rig.yaml
duration_s: 1.0
seed: 7
grid:
  faults.gear_1.index_error_amplitudes_m: [[], [7.0e-6]]
  faults.gear_2.runout_eccentricity_m: [0.0, 5.0e-6]
  operating.output_torque_n_m: [20.0, 80.0]
random:
  n: 8
  keys:
    faults.gear_1.index_error_amplitudes_m: {choice: [[], [3.0e-6], [1.0e-5]]}
    faults.gear_2.runout_eccentricity_m: {uniform: [0.0, 8.0e-6]}
bag: {topics: cm, float32: true, compression: zstd}
