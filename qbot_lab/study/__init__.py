"""The paper's artefacts: the end-to-end Table 2 reproduction, the switching-fault experiment, the CAV
Section 7 example, the sweeps, the robustness suite over training seeds (:mod:`.robustness`), the closed-loop
comparison of drivers (:mod:`.loop_comparison`) and their figures. What the layer above (:mod:`qbot_lab.viz`)
takes from here it takes from this package alone (:data:`__all__`), loaded on first use.

May import: every layer below it (core, :mod:`qbot_lab.sim`, :mod:`qbot_lab.cav`, :mod:`qbot_lab.data`,
:mod:`qbot_lab.loop`, :mod:`qbot_lab.diagnosis`); never :mod:`qbot_lab.viz` or :mod:`qbot_lab.cli`."""

__all__ = ["make_driver", "loop_model"]


def __getattr__(name: str):
    if name in __all__:  # the closed loop's model, tier and drivers, for the example video
        from qbot_lab.study import loop_comparison

        return getattr(loop_comparison, name)
    raise AttributeError(f"module 'qbot_lab.study' has no attribute {name!r}")
