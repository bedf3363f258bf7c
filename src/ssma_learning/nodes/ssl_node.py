#!/usr/bin/env python3
"""ssl_node: the BEV segmenter's head trained online while driving (see ssma_learning.ros.nodes.ssl_node)."""

import sys

from ssma_learning.ros.nodes.ssl_node import main

if __name__ == "__main__":
    sys.exit(main())
