"""The paper's artefacts: the end-to-end Table 2 reproduction, the switching-fault experiment, the CAV
Section 7 example, the sweeps, the closed-loop comparison of drivers (:mod:`.closed_loop`) and their figures.

May import: every layer below it (core, :mod:`qbot_lab.sim`, :mod:`qbot_lab.cav`, :mod:`qbot_lab.data`,
:mod:`qbot_lab.loop`, :mod:`qbot_lab.diagnosis`); never :mod:`qbot_lab.viz` or :mod:`qbot_lab.cli`."""
