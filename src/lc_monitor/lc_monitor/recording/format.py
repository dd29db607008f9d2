"""What a bag of ours holds beyond rosbag2's layout: the names both the writer and the reader use.

The scenario a run was started with is stored as the MCAP metadata record ``lcsim_scenario``
(key ``scenario_yaml``), so ``lcsim analyze`` can rebuild the loop model without the live nodes.
"""

from __future__ import annotations

__all__ = ["DROPS_KEY", "MCAP_MAGIC", "SCENARIO_KEY", "SCENARIO_METADATA"]

SCENARIO_METADATA = "lcsim_scenario"
SCENARIO_KEY = "scenario_yaml"
MCAP_MAGIC = b"\x89MCAP0\r\n"
"""The 8 bytes that open and close every MCAP file."""
# metadata.yaml: our recorder's drop accounting, a top-level key beside rosbag2's
# ``rosbag2_bagfile_information`` (BagRecorder.drops()).
DROPS_KEY = "lcsim_recording"
