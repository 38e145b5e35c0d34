"""The graph's contract: topic names, message types, QoS, sign conventions (rpr_interfaces.topics),
and numpy <-> message conversion (rpr_interfaces.convert, which needs the ROS message packages)."""
