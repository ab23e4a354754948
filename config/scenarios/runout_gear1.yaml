# Run-out on gear 1: eccentricity 7 um at 270 deg (paper, section 3).
gear_simulator:
  ros__parameters:
    extends: ../table1_rig.yaml
    faults:
      gear_1:
        runout_eccentricity_m: 7.0e-6
        runout_angle_rad: 4.71238898038469       # 270 deg
