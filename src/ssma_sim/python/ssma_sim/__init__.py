"""Python side of the SSMA simulator: the ROS-free core of the data-collection driver."""
