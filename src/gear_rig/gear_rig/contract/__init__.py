"""The rig contract: one place for every fact a publisher and a subscriber share.

* :mod:`~gear_rig.contract.channels`: topic names, message type names, channel names and units;
* :mod:`~gear_rig.contract.stamps`: simulated time <-> ``builtin_interfaces/Time``;
* :mod:`~gear_rig.contract.typestore`: the rosbags typestore (ROS 2 Jazzy + gear_msgs);
* :mod:`~gear_rig.contract.truth`: the ground truth as data (nominal gearing, fault labels).

Nothing here imports rclpy (the QoS profiles, which need it, are in
:mod:`gear_rig.contract.qos` and are imported by the ROS layers only).
"""
