"""The V2V channel: latency, jitter, loss and duplication; the receiver keeps the newest message it has."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.sim.channel import Channel
from qbot_lab.sim.config import ChannelConfig
from qbot_lab.sim.experiment import simulate

K = 200
TIMES = np.arange(K) * 0.1


def run_channel(config: ChannelConfig, delay: float = 0.0, seed: int = 0):
    """Send payload = sequence number on one link; return what the receiver holds at every 10 ms tick."""
    channel = Channel(config, [np.random.default_rng(seed)], TIMES, np.full((1, 1, K), delay),
                      np.zeros((1, 1, K), dtype=bool))
    channel.listen(np.arange((K - 1) * 10) * 0.01)
    values, seqs = [], []
    for k in range(K - 1):
        channel.send(k, np.array([[float(k)]]))
        v, s = channel.receive(slice(10 * k, 10 * k + 10))
        values.append(v[:, 0, 0])
        seqs.append(s[:, 0, 0])
    return channel, np.concatenate(values), np.concatenate(seqs)


def test_perfect_channel_is_a_pass_through():
    _, values, seqs = run_channel(ChannelConfig())
    ticks = np.arange(len(values))
    assert np.array_equal(seqs, ticks // 10)
    assert np.array_equal(values, ticks // 10)


def test_latency_and_fault_delay_shift_arrivals_to_the_tick():
    _, _, seqs = run_channel(ChannelConfig(latency=0.03), delay=1.0)
    tick_time = np.arange(len(seqs)) * 0.01
    expected = np.floor((tick_time - 1.03) / 0.1 + 1e-9)
    assert np.array_equal(seqs, np.where(expected >= 0, expected, -1))


def test_loss_holds_the_last_good_value():
    channel, values, seqs = run_channel(ChannelConfig(loss=0.3), seed=1)
    stats = channel.statistics(0)[0]
    assert 40 < stats["lost"] < 80
    assert np.all(np.diff(seqs) >= 0)
    lost = ~np.isfinite(channel.arrival[0, 0])
    assert not np.isin(seqs, np.flatnonzero(lost)).any(), "a lost message is never used"
    assert np.array_equal(values[seqs >= 0], seqs[seqs >= 0]), "the held value is the held message's"


def test_jitter_reorders_but_the_receiver_never_goes_back():
    channel, values, seqs = run_channel(ChannelConfig(jitter=0.35), seed=2)
    assert channel.statistics(0)[0]["discarded_late"] > 10, "messages overtook each other"
    assert np.all(np.diff(seqs) >= 0)
    assert np.array_equal(values[seqs >= 0], seqs[seqs >= 0])


def test_duplicates_change_nothing_the_receiver_uses():
    plain = run_channel(ChannelConfig(jitter=0.05), seed=3)
    doubled = run_channel(ChannelConfig(jitter=0.05, duplication=0.5), seed=3)
    assert doubled[0].statistics(0)[0]["duplicated"] > 50
    assert np.array_equal(plain[1], doubled[1])


def test_messages_carry_sender_sequence_time_and_payload():
    channel, _, _ = run_channel(ChannelConfig())
    first, last = channel.messages(0, 1)[0], channel.messages(0, 1)[-1]
    assert (first.sender, first.seq, first.send_time, first.payload) == (1, 0, 0.0, 0.0)
    assert last.seq == K - 2 and last.send_time == pytest.approx(TIMES[K - 2])


def test_a_lossy_platoon_still_runs_and_reports_its_channel(config):
    cfg = config.replace(sim={"duration": 10.0}, channel={"loss": 0.2, "latency": 0.02, "jitter": 0.2})
    run = simulate(cfg, [4])[0]
    stats = run.meta["channel"]
    assert len(stats) == 2 and all(s["lost"] > 0 for s in stats)
    assert np.all(np.diff(run.msg_seq, axis=1) >= 0)
