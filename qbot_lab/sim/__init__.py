"""The QBot 2e testbed: configuration, the platoon scene (MjSpec), the robots' own control loops, the batched
MuJoCo testbed, the V2V channel, the fault classes (:mod:`qbot_lab.sim.faults`, one file each), the platoon law
with its step API (:mod:`qbot_lab.sim.experiment`) and the Gymnasium environment (:mod:`qbot_lab.sim.env`).

May import: the top-level ``qbot_lab`` modules only (errors, paths, seeding, signals, config, runs)."""
