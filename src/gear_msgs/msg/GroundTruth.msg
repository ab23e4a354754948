# The operating point and the injected faults: what makes a recorded bag a labelled data set.
# Published when anything in it changes and periodically (latched, transient-local QoS).

std_msgs/Header header                    # stamp = simulated time from which this holds
uint64 first_sample_index                 # first sample (of the block topics) this holds from
string scenario                           # free-form label, e.g. 'index_error_gear1'
float64 output_torque_n_m                 # [N m] commanded load torque on the output inertia
float64 input_speed_rad_s                 # [rad/s] commanded input shaft speed (sign = direction)
float64 shaft_frequency_hz                # [Hz] input shaft rotation frequency |speed| / (2 pi)
float64 gear_mesh_frequency_hz            # [Hz] GMF = n_teeth_1 * shaft frequency
GearFault[] gear_faults                   # one per gear (gear 1, gear 2)
string config_yaml                        # the full parameter set in the ROS 2 YAML layout
