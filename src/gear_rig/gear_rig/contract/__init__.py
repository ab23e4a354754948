"""The rig contract: one place for every fact a publisher and a subscriber share.

* :mod:`~gear_rig.contract.channels`: topic names, message type names, channel names and units;
* :mod:`~gear_rig.contract.stamps`: simulated time <-> ``builtin_interfaces/Time``;
* :mod:`~gear_rig.contract.typestore`: the rosbags typestore (ROS 2 Jazzy + gear_msgs);
* :mod:`~gear_rig.contract.truth`: the ground truth as data (nominal gearing, fault labels).

* :mod:`~gear_rig.contract.qos`: the QoS profiles of the flow-control policy (rclpy is imported
  when a profile is built, not when the module is).

Importing any of these needs no ROS.
"""
