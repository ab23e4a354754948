# Ground truth of the faults injected on one gear (the paper's eqs. 3 and 4).

uint8 gear_index                          # 1 = gear on the input shaft, 2 = on the output shaft
uint16 n_teeth                            # [1]
float64[] index_error_amplitudes_m        # [m] eq. 3 harmonic amplitudes A_1..A_N along the pitch circle
uint16 index_error_reference_tooth        # [1] tooth whose index error is zero (1-based)
float64 index_error_phase_rad             # [rad] phase of the eq. 3 harmonics
float64[] index_error_left_m              # [m] resulting error per tooth, left flanks (tooth 1 first)
float64[] index_error_right_m             # [m] resulting error per tooth, right flanks
float64 runout_eccentricity_m             # [m] eccentricity e_i of eq. 4
float64 runout_angle_rad                  # [rad] angle theta_ei of eq. 4
