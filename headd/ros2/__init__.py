"""ROS 2 on headd's Zenoh bus, as rmw_zenoh carries it (issue 18, in progress): the
graph's key expressions and liveliness tokens (:mod:`headd.ros2.graph`) and the ROS 2
Jazzy message types, their CDR and their type hashes (:mod:`headd.ros2.messages`)."""
