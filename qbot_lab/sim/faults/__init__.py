"""Fault classes of the QBot testbed, one file each, registered by name as they are imported: ``none``,
``motor``, ``fdi``, ``delay``, ``dos``, ``switching``, then the fault zoo (message attacks from the V2V-misbehaviour
literature's list: ``bias``, ``scaling``, ``stale``, ``random_speed``, ``stop``, ``replay``; physical faults:
``torque``, ``encoder``). This order is the order of ``--fault`` choices and of the ``[fault.*]`` tables in a run's
metadata.
A new class is one new file: a :class:`Fault` subclass with its ``Settings`` dataclass, decorated with
:func:`register`. May import: the top-level ``qbot_lab`` modules only."""
# isort: skip_file  (the import order below is the registration order)

from qbot_lab.sim.faults.base import (Fault, FaultConfig, FaultEffects, FaultRealization, LinkAttack, TimeGrid,
                                      fault_names, fault_settings, get_fault, link_name, register,
                                      unregister)
from qbot_lab.sim.faults import healthy  # noqa: F401
from qbot_lab.sim.faults import motor  # noqa: F401
from qbot_lab.sim.faults import fdi  # noqa: F401
from qbot_lab.sim.faults import delay  # noqa: F401
from qbot_lab.sim.faults import dos  # noqa: F401
from qbot_lab.sim.faults import switching  # noqa: F401
from qbot_lab.sim.faults import bias  # noqa: F401
from qbot_lab.sim.faults import scaling  # noqa: F401
from qbot_lab.sim.faults import stale  # noqa: F401
from qbot_lab.sim.faults import random_speed  # noqa: F401
from qbot_lab.sim.faults import stop  # noqa: F401
from qbot_lab.sim.faults import replay  # noqa: F401
from qbot_lab.sim.faults import torque  # noqa: F401
from qbot_lab.sim.faults import encoder  # noqa: F401

__all__ = ["Fault", "FaultConfig", "FaultEffects", "FaultRealization", "LinkAttack", "TimeGrid", "fault_names",
           "fault_settings", "get_fault", "link_name", "register", "unregister"]
