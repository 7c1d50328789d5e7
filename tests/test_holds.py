"""Held speeds from the followers' message sequence numbers (the operator input that explains lost messages)."""

import numpy as np

from qbot_lab.diagnosis.operators.holds import (
    HoldReader,
    LateWatch,
    excess_age,
    hold_gate,
    hold_open,
    held_speed,
    late_links,
    longest_hold,
)


def _seq_with(samples, lag=0, bursts=()):
    """Sequence numbers of a link with a constant ``lag`` and bursts (start, end) in which nothing arrives."""
    seq = np.arange(samples) - lag
    seq[seq < 0] = -1
    for start, end in bursts:
        seq[start:end] = seq[start - 1]
    return seq.astype(float)


def test_a_constant_delay_is_no_hold_and_a_burst_is_held():
    speed = np.sin(np.arange(200) / 7.0)
    delayed = _seq_with(200, lag=15)
    assert np.array_equal(held_speed(speed, delayed), speed), "the link's usual age is taken off"
    assert not excess_age(delayed).any()
    burst = _seq_with(200, lag=1, bursts=[(50, 80)])
    held = held_speed(speed, burst)
    assert np.all(held[50:80] == held[49]) and np.array_equal(held[80:], speed[80:])
    assert excess_age(burst)[79] == 30 and longest_hold(burst, 100)[120] == 30 and longest_hold(burst, 10)[120] == 0


def test_the_streaming_reader_equals_the_whole_run():
    rng = np.random.default_rng(3)
    speeds, seqs = rng.normal(size=(2, 300)), np.stack([_seq_with(300, lag=3, bursts=[(40, 52), (100, 190)]),
                                                        _seq_with(300, lag=12, bursts=[(200, 230)])])
    reader = HoldReader((2,), reach=64)
    streamed, excess = [], []
    for k in range(300):
        streamed.append(reader.step(speeds[:, k], seqs[:, k]).copy())
        excess.append(reader.excess.copy())
    for link in range(2):
        assert np.array_equal(np.array(streamed)[:, link], held_speed(speeds[link], seqs[link], reach=64))
        assert np.array_equal(np.array(excess)[:, link], excess_age(seqs[link]))


def test_the_gate_lies_halfway_between_the_other_classes_holds_and_the_lost_messages():
    quiet, glitch = _seq_with(200, lag=1), _seq_with(200, lag=1, bursts=[(20, 22)])  # no hold, a 2-sample one
    lossy = [_seq_with(200, lag=1, bursts=[(30, 41)]), _seq_with(200, lag=1, bursts=[(60, 80), (90, 95)])]
    as_runs = [np.stack([np.arange(200.0), seq]) for seq in (quiet, glitch, *lossy)]  # link 2 carries them
    assert hold_gate(as_runs[2:], as_runs[:1], target=3) == 6  # halfway between 0 and the shorter run's 11
    assert hold_gate(as_runs[2:], as_runs[:2], target=3) == 7  # between 2 and 11, rounded up
    assert hold_gate([], as_runs[:2], target=3) == 3  # nothing of its own: just above the others
    opened = hold_open(as_runs[2], 3, 6, window=50)
    assert not opened[:35].any() and opened[35:91].all() and not opened[91:].any()


def test_a_link_that_delivers_later_than_the_others_is_late_and_a_burst_or_the_platoon_s_latency_is_not():
    window = 20
    on_time, slow = _seq_with(300, lag=1), _seq_with(300, lag=2)  # a 1-sample delay beyond the usual latency
    bursty = _seq_with(300, lag=1, bursts=[(100, 110), (150, 152)])
    late = late_links(np.stack([on_time, slow, bursty]), window)
    assert not late[:, :window].any(), "never before a full window"
    assert late[1, window:].all() and not late[[0, 2]].any()
    assert not late_links(np.stack([slow, slow]), window).any(), "the platoon's usual latency ages every link"
    assert not late_links(np.stack([bursty, on_time]), window).any(), "a burst shorter than the window"
    assert not late_links(slow[None], window).any(), "one link: no other to compare with"
    onset = on_time.copy()
    onset[150:] -= 3  # a delay of 3 samples from sample 150
    late = late_links(np.stack([onset, on_time]), window)[0]
    assert not late[: 150 + window].any() and late[150 + window :].all(), "late once a whole window is"


def test_the_streaming_watch_equals_the_whole_run():
    seqs = np.stack([_seq_with(300, lag=4, bursts=[(40, 52)]), _seq_with(300, lag=1, bursts=[(100, 190)]),
                     _seq_with(300, lag=1)])
    watch = LateWatch(3, 1, window=30)
    streamed = np.array([watch.step(seqs[:, k : k + 1])[:, 0] for k in range(300)]).T
    assert np.array_equal(streamed, late_links(seqs, 30)) and streamed[0].any() and streamed[1].any()
