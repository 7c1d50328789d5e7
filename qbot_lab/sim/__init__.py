"""The QBot 2e testbed: configuration, the platoon scene (MjSpec), the robots' own control loops, the batched
MuJoCo testbed, the V2V channel, the followers' depth sensor and range law (:mod:`qbot_lab.sim.rangefinder`),
the orders a mitigation gives (:mod:`qbot_lab.sim.mitigation`), the fault classes (:mod:`qbot_lab.sim.faults`,
one file each), the platoon law with its step API (:mod:`qbot_lab.sim.experiment`) and the Gymnasium environment
(:mod:`qbot_lab.sim.env`).

May import: the top-level ``qbot_lab`` modules only (errors, paths, seeding, signals, config, runs)."""
