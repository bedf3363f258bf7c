"""SSMA learning, ROS-free: the Go/No-Go labeler, proprioceptive datasets, the LSTM and its trainer."""
