#!/usr/bin/env python3
"""proprio_node: online mobility estimates from the IMU and the vehicle state.

See ssma_learning.ros.nodes.proprio_node.
"""

import sys

from ssma_learning.ros.nodes.proprio_node import main

if __name__ == "__main__":
    sys.exit(main())
