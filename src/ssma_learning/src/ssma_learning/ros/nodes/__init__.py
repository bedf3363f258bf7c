"""The rospy nodes of ssma_learning (src/ssma_learning/nodes/*.py run their ``main``).

proprio_node (LSTM estimates), visual_node (BEV segmentation of the camera) and ssl_node
(the segmenter's head trained online); camera holds what visual_node and ssl_node share.
"""
