"""The ``ssma`` commands of ssma_learning that work on recorded runs, offline (ssma_eval.cli
maps them by module name): bev-dataset, dataset, score-lstm, train-cnn and train-ssl.

They read bags through ssma_learning.ros (bag_source, drive_replay) without a ROS node.
"""
