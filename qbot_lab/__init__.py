"""qbot_lab: a MuJoCo testbed of the QBot 2e platoon fault-classification experiment."""

__version__ = "0.1.0"
