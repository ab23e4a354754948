# Table 1 rig without faults.
gear_simulator:
  ros__parameters:
    extends: ../table1_rig.yaml
