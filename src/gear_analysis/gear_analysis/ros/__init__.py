"""The ROS 2 layer of gear_analysis: the analyzer node (the only rclpy user)."""
