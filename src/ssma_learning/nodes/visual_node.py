#!/usr/bin/env python3
"""visual_node: BEV mobility segmentation of the front camera (see ssma_learning.ros.nodes.visual_node)."""

import sys

from ssma_learning.ros.nodes.visual_node import main

if __name__ == "__main__":
    sys.exit(main())
