"""gear_analysis: condition monitoring for the virtual gearbox rig (plain NumPy/SciPy).

Nothing in this package's core modules imports rclpy; only ``gear_analysis.ros.analyzer_node``
does.
"""
__version__ = '0.1.0'
