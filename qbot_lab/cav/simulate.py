"""Simulating the CAV platoon: many runs at once, vectorised over runs, written as testbed :class:`Run` records.

The composed platoon (:class:`.platoon.Platoon`) is integrated with classical RK4 at ``sim.step`` (10 ms; the
fastest pole, model 2's electrical one near -70 1/s, gives h lambda = -0.7, well inside RK4's stability region),
all runs of a batch in one array. The faults act as the paper writes them, through the platoon's inputs:

* ``fdi`` (4.2): ``d_k = delta_f(t)`` on the link into vehicle k (band-limited noise, :mod:`qbot_lab.signals`);
* ``delay`` (4.3), a true delay: vehicle k receives ``v_{k-1}(t - tau)`` (tau constant per run), written as the
  input ``d_k = v_{k-1}(t - tau) - v_{k-1}(t)``, the delayed speed taken from the run's own history (held over a
  step; zero before t = tau: the platoon starts at rest);
* the fault zoo's message attacks likewise: the message reads ``g v_{k-1}(t - tau) + d`` with the attack's gain
  ``g`` (scaling; 0 for a stop or a random speed), offset ``d`` (bias, random speed) and source ``tau`` (a stale
  value's or a replayed stretch's age, sent under fresh sequence numbers);
* ``motor`` (4.1): the struck vehicle's motor constant (vehicle 2's in the paper) becomes
  ``C~(t) = 0.8 C + delta_C(t)`` in both the torque and the back-EMF (the bond graph's gyrator), i.e. A changes by
  ``(C~(t) - C) dA/dC`` in its block (the zoo's ``torque``: ``C~ = (1 - loss) C``).

Speeds are recorded every ``sim.sample_time``; positions are integrated from them for replays; yaw rates are zero
(the platoon drives straight). Run seeds split into the same named streams as the testbed's. Each fault class
(:mod:`qbot_lab.cav.faults`, one file each) draws its segment and writes its effect into those inputs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from qbot_lab.cav.config import CAVConfig
from qbot_lab.cav.faults import FaultInputs, get_fault
from qbot_lab.runs import SCHEMA_VERSION, Run
from qbot_lab.seeding import streams
from qbot_lab.signals import band_limited_noise

__all__ = ["simulate"]


def _platoon(config: CAVConfig):
    from qbot_lab.cav.platoon import Platoon

    return Platoon(config.platoon.models)


def simulate(config: CAVConfig, seeds: Sequence[int]) -> list[Run]:
    """Simulate one run per seed (vectorised over the runs); returns them in seed order."""
    from qbot_lab import __version__
    from qbot_lab.config import to_mapping

    platoon = _platoon(config)
    sys, n, runs = platoon.system, platoon.size, len(seeds)
    h, steps = config.sim.step, int(round(config.sim.duration / config.sim.step))
    every = int(round(config.sim.sample_time / h))
    t_steps = np.arange(steps + 1) * h
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    b_vstar = B[:, sys.input_labels.index("vstar")]
    speed_of = np.asarray(sys.C)  # (n, states)

    references, faults = [], []
    for seed in seeds:
        rng = streams(int(seed))
        period = float(rng["reference"].uniform(*config.reference.period))
        noise = band_limited_noise(rng["reference"], duration=config.sim.duration,
                                   amplitude=config.reference.amplitude, period=period)
        references.append((period, noise(t_steps)))
        faults.append(get_fault(config.fault.name).segments(config, rng["fault"]))
    vstar = np.stack([r[1] for r in references])  # (runs, steps + 1)

    inputs = FaultInputs.none(runs, steps)  # per run and step: what the faults change on the links and motors
    b_link = np.vstack([np.zeros(len(b_vstar))] + [B[:, sys.input_labels.index(f"d{k}")] if k > 1 else
                                                   np.zeros(len(b_vstar)) for k in range(1, n + 1)])
    for r, segments in enumerate(faults):
        for seg in segments:
            get_fault(seg["name"]).act(seg, t_steps, inputs, r, platoon)
    link_add, link_vehicle, delay_steps, motor = inputs.link_add, inputs.link_vehicle, inputs.delay_steps, \
        inputs.motor

    # time-major copies, so each step reads contiguous memory
    vstar_t, add_t, vehicle_t = np.ascontiguousarray(vstar.T), np.ascontiguousarray(link_add.T), \
        np.ascontiguousarray(link_vehicle.T)
    lag_t, motor_t, gain_t = (np.ascontiguousarray(a.T) for a in (delay_steps, motor, inputs.link_gain))
    struck_t = np.ascontiguousarray(inputs.motor_vehicle.T)
    # States are rows (states, runs), and A is applied entry by entry: elementwise arithmetic gives every run the
    # same bits whatever else is in the batch (a BLAS product does not), and A is sparse (block bidiagonal).
    entries = [(i, j, float(A[i, j])) for i in range(A.shape[0]) for j in range(A.shape[1]) if A[i, j] != 0.0]
    struck = sorted(set(np.unique(inputs.motor_vehicle)) - {0})  # the vehicles some run's motor fault strikes

    def motor_entries(k: int) -> list[tuple[int, int, float]]:
        block, dA = platoon.blocks[k - 1], platoon.vehicles[k - 1].dA_dC
        return [(block.start + i, block.start + j, float(dA[i, j])) for i in range(3) for j in range(3)
                if dA[i, j] != 0.0]

    motor_blocks = [(k, motor_entries(k)) for k in struck]
    speed_index = [int(np.flatnonzero(row)[0]) for row in speed_of]  # each vehicle's speed state
    x = np.zeros((A.shape[0], runs))
    history = np.zeros((steps + 1, n, runs))  # every vehicle's speed at every step, for delayed links
    rows = np.arange(runs)
    any_motor, any_delay = bool(motor.any()), bool(delay_steps.any())
    any_gain = bool(np.any(inputs.link_gain != 1.0))

    def derivative(state, base, dm, delayed, sender_state, delaying, late, scaling):
        """x' of every run at one RK4 stage (inputs held over the step), shape (states, runs); ``dm``: per struck
        vehicle, each run's motor-constant deviation there."""
        dx = base.copy()
        for i, j, a in entries:
            dx[i] += a * state[j]
        if any_motor:
            for (_, block), deviation in zip(motor_blocks, dm):
                for i, j, a in block:
                    dx[i] += deviation * (a * state[j])
        if any_delay or any_gain:
            sent = state[sender_state, rows]  # each faulty link's sender's speed now
        if any_delay:  # the link input that replaces the sender's speed by its delayed value
            dx += (delayed - sent) * delaying
        if any_gain:  # and the one that scales the speed the message reads (delayed, or the sender's own)
            dx += (np.where(late, delayed, sent) if any_delay else sent) * scaling
        return dx

    delayed = sender_state = delaying = late = scaling = None
    for n_step in range(steps):
        history[n_step] = x[speed_index]
        lag, b = lag_t[n_step], b_link[vehicle_t[n_step]].T  # (states, runs)
        base = vstar_t[n_step] * b_vstar[:, None] + add_t[n_step] * b
        if any_delay or any_gain:
            sender = np.maximum(vehicle_t[n_step] - 2, 0)  # 0-based sender of the link
            sender_state = np.asarray(speed_index)[sender]
        if any_delay:
            past = n_step - lag
            delayed = np.where(past >= 0, history[np.maximum(past, 0), sender, rows], 0.0)
            late = lag > 0
            delaying = late * b
        if any_gain:
            scaling = (gain_t[n_step] - 1.0) * b
        dm = [np.where(struck_t[n_step] == k, motor_t[n_step], 0.0) for k, _ in motor_blocks] if any_motor else None
        stage = (base, dm, delayed, sender_state, delaying, late, scaling)
        k1 = derivative(x, *stage)
        k2 = derivative(x + 0.5 * h * k1, *stage)
        k3 = derivative(x + 0.5 * h * k2, *stage)
        k4 = derivative(x + h * k3, *stage)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    history[steps] = x[speed_index]
    history = history.transpose(2, 1, 0)  # (runs, n, steps + 1)

    sample = np.arange(0, steps + 1, every)
    t = t_steps[sample]
    out = []
    for r, seed in enumerate(seeds):
        v = history[r][:, sample]
        received = np.vstack([vstar[r, sample], v[:-1]])  # what each cruise control was told
        lag, gain = delay_steps[r, sample], inputs.link_gain[r, sample]
        scaled = bool(np.any(gain != 1.0))
        for k in range(2, n + 1):
            faulty = link_vehicle[r, sample] == k
            delayed_v = np.where(sample - lag >= 0, history[r, k - 2, np.maximum(sample - lag, 0)], 0.0)
            source = np.where(lag > 0, delayed_v, received[k - 1])  # the speed the message reads
            received[k - 1] = np.where(faulty & (lag > 0), delayed_v,
                                       received[k - 1] + np.where(faulty, link_add[r, sample], 0.0))
            if scaled:
                received[k - 1] += np.where(faulty, (gain - 1.0) * source, 0.0)
        msg = np.tile(np.arange(len(sample)), (n - 1, 1)).astype(float)  # the sample each follower holds
        for k in range(2, n + 1):
            lagged = (lag > 0) & (link_vehicle[r, sample] == k) & ~inputs.forged[r, sample]
            msg[k - 2] = np.where(lagged, np.maximum(np.floor((sample - lag) / every), -1), msg[k - 2])
        start = (n - 1 - np.arange(n))[:, None] * config.platoon.spacing
        x_pos = start + np.concatenate([np.zeros((n, 1)), np.cumsum(0.5 * (v[:, 1:] + v[:, :-1]), axis=1)
                                        * config.sim.sample_time], axis=1)
        pose = np.stack([x_pos, np.zeros_like(v), np.zeros_like(v)], axis=-1)
        segments = [{k: val for k, val in seg.items() if k != "values"} for seg in faults[r]]
        fault = segments[0] if config.fault.name != "switching" else {"name": "switching", "segments": segments}
        meta = {"platform": "cav", "config": to_mapping(config), "seed": int(seed), "fault": fault,
                "reference_period": references[r][0], "schema_version": SCHEMA_VERSION,
                "versions": {"qbot_lab": __version__}}
        out.append(Run(t=t, v=v, yaw_rate=np.zeros_like(v), v_ref=vstar[r, sample], v_des=received, pose=pose,
                       msg_seq=msg, label=config.fault.name, meta=meta))
    return out
