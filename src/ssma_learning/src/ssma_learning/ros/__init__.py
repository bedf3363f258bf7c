"""The ROS layer of ssma_learning.

- ``nodes/``: the rospy nodes (proprio_node, visual_node, ssl_node; src/ssma_learning/nodes/*.py
  run them).
- shared by the nodes and the offline commands (``ssma_learning.offline``), no rospy node
  needed: ``bag_source`` (bag reading), ``drive_replay`` (a drive replayed through
  proprio_node's estimator), ``poses`` (poses of geometry_msgs, ``FrameSelector``),
  ``footprint`` (the ground-truth class under the vehicle) and ``messages`` (the
  MobilityEstimate and Image outputs, built alike online and offline).
"""
