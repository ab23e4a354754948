"""Files the simulator writes: rosbag2 (MCAP) recordings of the rig."""
