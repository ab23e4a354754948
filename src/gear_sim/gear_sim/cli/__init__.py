"""The ``gear-sim`` command: ``quasistatic`` and ``simulate`` (offline, no ROS)."""
