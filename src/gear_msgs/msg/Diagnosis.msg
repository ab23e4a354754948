# One analysis verdict over one window of revolutions.

std_msgs/Header header                    # stamp = simulated time of the window's last sample
builtin_interfaces/Time window_start      # simulated time of the window's first sample
uint64 window_first_sample_index          # index of the window's first sample
uint64 window_n_samples                   # samples in the window
float64 window_revolutions                # [1] input shaft revolutions averaged
float64 output_torque_n_m                 # [N m] operating point of the window (ground truth)
float64 input_speed_rad_s                 # [rad/s]
string source_topic                       # the signal the verdict rests on
GearDiagnosis[] gears                     # per gear, or one entry for a 1:1 pair
string source                             # what the verdict rests on: 'vibration' (TSA + GMF band
                                          # AM/PM demodulation of a vibration channel) or 'lte'
                                          # (transmission error from the encoders)
string[] metric_names                     # condition metrics of the window (FM0, FM4, NA4, ...)
float64[] metric_values                   # same length as metric_names, [1] unless the name says
