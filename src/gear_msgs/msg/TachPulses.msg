# Once-per-revolution tachometer (keyphasor) of one shaft: the times at which the shaft's reference
# mark passed the sensor, as the counter/timer input of a DAQ records them. Pulse times, not a
# sampled pulse train: order tracking needs exactly these times, a sampled train only bounds them
# to one sample, and a revolution is a handful of numbers instead of 75,000 samples.

std_msgs/Header header            # stamp = simulated time of interval_end_s; frame_id = rig name
string shaft                      # 'input' (gear 1) or 'output' (gear 2)
uint64 first_pulse_index          # index of pulse_times_s[0] since the stream started (a jump is a gap)
float64 interval_start_s          # [s] simulated time the message covers: [start, end)
float64 interval_end_s            # [s]
float64 timer_resolution_s        # [s] quantisation of the pulse times (period of the counter clock)
float64[] pulse_times_s           # [s] simulated time of each pulse in the interval, ascending
