"""The paper's five-vehicle heterogeneous CAV platoon (Sections 3, 4, 6.1-6.2, 7): linear vehicle models with PI
cruise control (python-control), the three faults with a true V2V delay, model-based transmissibility operators,
a vectorised run generator writing the testbed's run and dataset formats, and the Section 7 switching example."""
