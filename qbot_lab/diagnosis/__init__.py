"""Diagnosis: fault classification from output-only measurements. FIR and rational transmissibility operators
and the offline experts built from them, their order selection, the causal novice networks and DAgger, the online
classifier, the eight classic baselines and scoring.

May import: the top-level ``qbot_lab`` modules, :mod:`qbot_lab.data`, and the simulators (for rollouts) through
:mod:`qbot_lab.data.platforms`."""
