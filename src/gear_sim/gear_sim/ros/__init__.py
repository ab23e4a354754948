"""The ROS 2 layer of gear_sim: the simulator and recorder nodes (the only rclpy users)."""
