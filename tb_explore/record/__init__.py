"""ROS 2 bags of runs: ``BagRecorder`` writes one (MCAP), ``read_bag`` reads one back.

Needs the ``record`` extra (``pip install 'tb_explore[record]'``: mcap, mcap-ros2-support and
rosbags' type store for the standard ROS 2 message definitions).
"""

from __future__ import annotations

from tb_explore.record.bag import DEPTH_TOPICS, TOPICS, BagRecorder

__all__ = ["DEPTH_TOPICS", "TOPICS", "BagRecorder"]
