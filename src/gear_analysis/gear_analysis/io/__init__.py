"""Reading rig recordings (rosbag2 MCAP/SQLite) into arrays."""
