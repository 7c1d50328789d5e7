"""Recordings of real (or exported) platoon runs: read from the formats labs record in, turned into
:class:`~qbot_lab.runs.Run` records, and written back out.

:mod:`.recording` holds the format-free form (each robot's encoder counters, gyro, held V2V messages on its own
clock) and its conversion to and from runs; :mod:`.manifest` the TOML that says which file or topic is which robot;
one module per source: :mod:`.ros` (ROS 1 bags, ROS 2 bags in SQLite3 or MCAP), :mod:`.quarc` (QUARC MAT and CSV
logs), :mod:`.plain_csv` (this project's documented CSV); :mod:`.transfer` imports into and exports from dataset
folders.
"""
