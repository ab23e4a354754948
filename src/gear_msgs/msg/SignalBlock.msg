# A block of uniformly sampled, multichannel signal: every sampled topic of the rig uses it.
#
# Layout of data: sample-major, data[i * n_channels + c] is sample i of channel c, where
# n_channels = len(channel_names) and n_samples = len(data) / n_channels.
#
# Exactly one of data (float64) and data_f32 (float32, compact recordings) holds the samples; the
# other is empty. Readers take whichever is non-empty.

std_msgs/Header header           # stamp = simulated time of the first sample; frame_id = rig name
float64 sample_rate_hz           # [Hz] sampling rate of every channel
uint64 first_sample_index        # index of this block's first sample since the stream started
                                 # (continuous across blocks: a jump is a gap, i.e. lost samples)
uint32 n_samples                 # samples per channel in this block
string[] channel_names           # one name per channel, e.g. 'theta_1'
string[] units                   # SI unit of each channel, e.g. 'rad', 'N', 'm/s^2'
float64[] data                   # n_samples * n_channels values, sample-major (see above)
float32[] data_f32               # the same in float32 (compact bags); empty when data is filled
