"""Recorded data as it comes from an arm: the time base (:mod:`zonoftc.io.timebase`), the map
of a bag's topics onto the robot's sensors (:mod:`zonoftc.io.logmap`) and ROS 2 bags read and
written without a ROS install (:mod:`zonoftc.io.bag`). These modules know nothing of the
monitor: they turn files into samples on a grid."""
