"""A novice trained on one platoon size, slid along a platoon of another size without retraining.

Every network of the novice reads one follower's signals and its predecessor's (speeds, yaw rates, held speeds),
so the networks of one member can be moved to another by renaming those signals. :func:`slide` gives follower t
of the new platoon the networks, healthy levels, gates and lags of trained member min(t, last), where last is the
trained platoon's last member: beyond it, the nearest member downstream (the platoon's speed fluctuations change
along it, so the nearest one's input statistics are the closest). The model's size then stays that of the trained
platoon in what is learnt, and grows only by copies.
"""

from __future__ import annotations

import re
from dataclasses import replace

from qbot_lab.diagnosis.expert.classifier import Site
from qbot_lab.diagnosis.novice.causal import Novice
from qbot_lab.errors import QbotLabError

__all__ = ["slide"]

_SIGNAL = re.compile(r"^([a-z]+)(\d+)$")


def slide(novice: Novice, members: int) -> Novice:
    """``novice`` for a platoon of ``members`` robots (module docstring); the networks are copies, the trained
    novice is left as it was."""
    import torch

    trained = sorted({spec.target for spec in novice.specs})
    if not trained or trained[0] < 2:
        raise QbotLabError("only a novice whose every network watches one follower can be slid along a platoon")
    if members < 2:
        raise QbotLabError(f"a platoon has at least 2 members, got {members}")
    source_of = {t: min(max(t, trained[0]), trained[-1]) for t in range(2, members + 1)}
    specs, index = [], []  # in the trained novice's order: per group of one label, the members in turn
    for label in dict.fromkeys(spec.label for spec in novice.specs):
        for t, source in source_of.items():
            for i, spec in enumerate(novice.specs):
                if spec.label != label or spec.target != source:
                    continue
                specs.append(replace(spec, target=t, group=str(Site(label, t)), output=_moved(spec.output, source, t),
                                     inputs=tuple(_moved(name, source, t) for name in spec.inputs)))
                index.append(i)
    slid = Novice(specs, novice.classes_, novice.params)
    state = novice.net.state_dict()
    slid.net.load_state_dict({key: value[torch.tensor(index)].clone() for key, value in state.items()})
    levels = dict(zip(novice.detector_targets, novice.detector_levels_))
    slid.detector_levels_ = [levels[source_of[t]] for t in slid.detector_targets]
    slid.lag_weight_ = novice.lag_weight_
    return slid


def _moved(name: str, source: int, target: int) -> str:
    """Signal ``name`` of member ``source`` or its predecessor, renamed to ``target``'s (``v3`` -> ``v9``)."""
    match = _SIGNAL.match(name)
    if match is None or int(match[2]) not in (source, source - 1):
        raise QbotLabError(f"network signal {name!r} is not member {source}'s or its predecessor's: cannot slide")
    kind, member = match[1], int(match[2])
    return f"{kind}{target - (source - member)}"
