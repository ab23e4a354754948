"""The virtual gearbox rig: the contract both sides import, and the bringup.

* :mod:`gear_rig.contract`: what a publisher and a subscriber of the rig must agree on: topic and
  channel names with their SI units, message type names, stamps, the rosbags typestore of the
  bags, the ground-truth reader (nominal gearing and fault labels). Imports neither rclpy nor
  gear_sim nor gear_analysis, so both packages (and a user's own tools) can use it.
* :mod:`gear_rig.launcher`: ``gear-rig`` (runs the simulator, analyser and recorder as processes;
  ``set``/``get``/``service`` stand in for ``ros2 param``/``ros2 service``).
"""
