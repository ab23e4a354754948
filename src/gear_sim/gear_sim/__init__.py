"""gear_sim: the virtual gearbox test rig's simulation core (plain Python/NumPy/Numba).

Nothing in this package's core modules imports rclpy; only ``gear_sim.ros.simulator_node`` and the
other
ROS-facing modules named ``*_node`` / ``ros_*`` do.
"""
__version__ = '0.1.0'
