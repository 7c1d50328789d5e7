"""Fault classes of the CAV platoon, one file each, registered by name as they are imported: ``none``, ``motor``,
``fdi``, ``delay``, ``switching``, then the fault zoo's (``bias``, ``scaling``, ``stale``, ``random_speed``,
``stop``, ``replay``: message attacks; ``torque``: a weakened motor); this order is the order of the classes
everywhere. A new class is one new file:
a :class:`CAVFault` subclass that draws its parameters and acts on the platoon's inputs, decorated with
:func:`register`; a name that is not registered is refused. May import: the top-level ``qbot_lab`` modules."""
# isort: skip_file  (the import order below is the registration order)

from qbot_lab.cav.faults.base import (CAVFault, FaultInputs, LinkAttack, draw_fault, fault_names, get_fault, register,
                                      segment_inside)
from qbot_lab.cav.faults import healthy  # noqa: F401
from qbot_lab.cav.faults import motor  # noqa: F401
from qbot_lab.cav.faults import fdi  # noqa: F401
from qbot_lab.cav.faults import delay  # noqa: F401
from qbot_lab.cav.faults import switching  # noqa: F401
from qbot_lab.cav.faults import bias  # noqa: F401
from qbot_lab.cav.faults import scaling  # noqa: F401
from qbot_lab.cav.faults import stale  # noqa: F401
from qbot_lab.cav.faults import random_speed  # noqa: F401
from qbot_lab.cav.faults import stop  # noqa: F401
from qbot_lab.cav.faults import replay  # noqa: F401
from qbot_lab.cav.faults import torque  # noqa: F401

__all__ = ["CAVFault", "FaultInputs", "LinkAttack", "draw_fault", "fault_names", "get_fault", "register",
           "segment_inside"]
