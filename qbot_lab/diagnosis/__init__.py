"""Diagnosis: fault classification from output-only measurements, one sub-package per job: the transmissibility
operators (:mod:`.operators`), the offline experts built from them (:mod:`.expert`), the causal online novice
(:mod:`.novice`) and its training by DAgger (:mod:`.training`); beside them the model folder (:mod:`.models`), the
eight classic baselines (:mod:`.baselines`) and scoring (:mod:`.scoring`).

May import: the top-level ``qbot_lab`` modules, :mod:`qbot_lab.data`, :mod:`qbot_lab.loop` (a classifier drives
rollouts), and the simulators (for rollouts) through :mod:`qbot_lab.data.platforms`."""
