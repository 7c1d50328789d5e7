"""qbot_lab: a MuJoCo testbed of the QBot 2e platoon fault-classification experiment.

The names below are the package's Python surface, each loaded from its module on first use (PEP 562), so that
``import qbot_lab`` stays fast and imports neither torch, nor MuJoCo's renderer, nor scikit-learn::

    import qbot_lab as ql

    config = ql.ExperimentConfig()                           # the design tier; ql.lab_tier(config) the lab's
    runs = ql.simulate(config.replace(fault={"name": "fdi"}), seeds=[1, 2])
    model = ql.train(d0_runs, config, settings=ql.TrainingConfig.preset("quick"))
    model.predict(runs)                                      # one class per run

See the README's Python quickstart for a whole example.
"""

__version__ = "0.1.0"

import os as _os

# MuJoCo picks its OpenGL backend when it is first imported: offscreen EGL (software rendering on a machine
# without a GPU) unless the user chose another. Every qbot_lab module that imports mujoco comes after this.
_os.environ.setdefault("MUJOCO_GL", "egl")

#: Each public name and the module that defines it.
_EXPORTS = {
    "ExperimentConfig": "qbot_lab.sim.config",
    "lab_tier": "qbot_lab.sim.config",
    "load_config": "qbot_lab.sim.config",
    "simulate": "qbot_lab.sim.experiment",
    "Experiment": "qbot_lab.sim.experiment",
    "PlatoonEnv": "qbot_lab.sim.env",
    "fault_names": "qbot_lab.sim.faults",
    "Run": "qbot_lab.runs",
    "load_run": "qbot_lab.runs",
    "save_run": "qbot_lab.runs",
    "Dataset": "qbot_lab.data.dataset",
    "DatasetSpec": "qbot_lab.data.dataset",
    "generate": "qbot_lab.data.dataset",
    "import_recordings": "qbot_lab.recordings.transfer",
    "export_runs": "qbot_lab.recordings.transfer",
    "CAVConfig": "qbot_lab.cav.config",
    "TrainingConfig": "qbot_lab.diagnosis.training.config",
    "DaggerTrainer": "qbot_lab.diagnosis.training.dagger",
    "train": "qbot_lab.diagnosis.training.dagger",
    "Model": "qbot_lab.diagnosis.models",
    "load_model": "qbot_lab.diagnosis.models",
    "TransmissibilityExpert": "qbot_lab.diagnosis.expert.classifier",
    "Novice": "qbot_lab.diagnosis.novice.causal",
    "OnlineClassifier": "qbot_lab.diagnosis.novice.online",
    "reproduce": "qbot_lab.study.reproduce",
    "robustness": "qbot_lab.study.robustness",
    "platoons": "qbot_lab.study.platoons",
    "with_members": "qbot_lab.sim.config",
    "QbotLabError": "qbot_lab.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'qbot_lab' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
