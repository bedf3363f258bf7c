"""The ROS layer of ssma_learning: bag reading and the rospy nodes' classes."""
