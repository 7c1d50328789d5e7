"""The classifier in the loop: mitigation policies per fault class (:mod:`.policies`), the drivers that decide
(:mod:`.drivers`) and the closed-loop engine that runs a batch of platoons under a driver (:mod:`.engine`).

May import: the top-level ``qbot_lab`` modules, :mod:`qbot_lab.sim` and :mod:`qbot_lab.data`; a classifier
reaches a driver as an object it is given, so :mod:`qbot_lab.diagnosis` (above) can drive rollouts with it."""
