"""The paper's five-vehicle heterogeneous CAV platoon (Sections 3, 4, 6.1-6.2): linear vehicle models with PI
cruise control (python-control), the fault classes with a true V2V delay (:mod:`.faults`, one file each),
model-based transmissibility operators, and a vectorised run generator writing the testbed's run and dataset
formats. (The Section 7 example, which needs the classifiers, is :mod:`qbot_lab.study.cav_example`.)

May import: the top-level ``qbot_lab`` modules only."""
