"""Recordings in and out: every format round-trips a run bit for bit, bags written by other code are read, counter
wraps and robot clocks are undone, and each kind of bad file is one line and exit 2 with nothing written."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from qbot_lab.cli import main
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.recordings.recording import (NS, Encoders, Kinematics, Recording, RecordingError, RobotRecording,
                                           from_run, to_run)
from qbot_lab.recordings.transfer import EPOCH_NS, EXPORT_FORMATS, export_runs, import_recordings
from qbot_lab.sim.config import ExperimentConfig, lab_tier
from qbot_lab.sim.experiment import simulate

SIGNALS = ("t", "v", "yaw_rate", "v_ref", "v_des", "msg_seq", "gyro")


@pytest.fixture(scope="module")
def runs():
    """Short runs of both tiers and the paper's classes (the lab tier's channel drops and delays messages)."""
    design = ExperimentConfig().replace(sim={"duration": 6.0})
    lab = lab_tier(design)
    return [run for config, name, seed in ((design, "motor", 1), (lab, "fdi", 2), (lab, "delay", 3), (lab, "none", 4))
            for run in simulate(config.replace(fault={"name": name}), [seed])]


def assert_same(original, back):
    for name in SIGNALS:
        assert np.array_equal(getattr(original, name), getattr(back, name)), name
    assert back.label == original.label and back.meta["fault"]["name"] == original.meta["fault"]["name"]


@pytest.mark.parametrize("rate", [None, 50.0])
def test_a_run_made_a_recording_and_back_has_the_same_bits(runs, rate):
    kinematics = Kinematics()
    for run in runs:
        back = to_run(from_run(run, kinematics, rate, start_ns=EPOCH_NS), kinematics, 0.1)
        assert_same(run, back)
        assert np.array_equal(back.pose, run.pose)


@pytest.mark.parametrize("fmt", list(EXPORT_FORMATS))
def test_every_format_round_trips_through_files(runs, tmp_path, fmt):
    manifest = export_runs([(f"run{i}", run) for i, run in enumerate(runs)], tmp_path / "out", fmt)
    dataset = import_recordings(manifest, tmp_path / "imported")
    assert [e["label"] for e in dataset["runs"]] == [run.label for run in runs]
    imported = Dataset(tmp_path / "imported")
    imported.verify()
    for run, back in zip(runs, imported):
        assert_same(run, back)
        assert back.meta["source"]["clock"]["qbot2"] == "hardware"  # every export writes the base's stamps
        assert back.meta["source"]["v2v"] == "recorded"


def test_wrapped_counters_and_offset_clocks_are_undone(runs):
    """Kobuki counters start anywhere and wrap at 65536; each robot's receive times lag by its own delays."""
    kinematics, run = Kinematics(), runs[1]
    recording = from_run(run, kinematics, 50.0, start_ns=EPOCH_NS)
    rng = np.random.default_rng(0)
    robots = []
    for i, robot in enumerate(recording.robots):
        enc = robot.encoders
        start = 65536 - 40 - 300 * i  # within a second of the wrap
        robots.append(RobotRecording(robot.name, Encoders(enc.time_ns, (enc.left + start) % 65536,
                                                          (enc.right + start) % 65536, 65536, enc.clock),
                                     robot.gyro, robot.held, robot.pose))
    back = to_run(Recording(tuple(robots), run.label, recording.fault, reference=recording.reference), kinematics, 0.1)
    assert_same(run, back)
    assert int(np.max(robots[2].encoders.left)) < 65536

    from qbot_lab.recordings.recording import hardware_times

    hardware_ms = np.arange(0, 5000, 20) + 65000  # the base's millisecond stamp, wrapping at 65536
    delays = rng.exponential(2e6, hardware_ms.size).astype(np.int64)
    delays[::7] = 0  # some packets arrive at once
    receive = EPOCH_NS + 3 * NS + (hardware_ms - hardware_ms[0]) * 1_000_000 + delays
    aligned = hardware_times(receive, hardware_ms % 65536, 65536, 1_000_000)
    assert np.array_equal(aligned, EPOCH_NS + 3 * NS + (hardware_ms - hardware_ms[0]) * 1_000_000)


def test_bags_written_with_rosbags_own_serialiser_are_read(runs, tmp_path):
    """A bag this project did not shape: messages serialised field by field by rosbags, another frame id."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from qbot_lab.recordings.ros import TYPES, _typestore

    store, run = _typestore("ros2"), runs[2]
    recording = from_run(run, Kinematics(), 50.0, start_ns=EPOCH_NS)
    types = store.types
    header = types["std_msgs/msg/Header"]
    stamp = types["builtin_interfaces/msg/Time"]
    state = types[TYPES["ros2"]["core"]]
    v2v = types[TYPES["ros2"]["v2v"]]
    path = tmp_path / "bag"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for robot in recording.robots:
            enc = robot.encoders
            core = writer.add_connection(f"/{robot.name}/sensors/core", state.__msgtype__, typestore=store)
            for k, t in enumerate(enc.time_ns.tolist()):
                message = state(header=header(stamp=stamp(sec=t // NS, nanosec=t % NS), frame_id="b" * (k % 5)),
                                time_stamp=((t - EPOCH_NS) // 1_000_000) % 65536, bumper=0, wheel_drop=0, cliff=0,
                                left_encoder=int(enc.left[k]) % 65536, right_encoder=int(enc.right[k]) % 65536,
                                left_pwm=0, right_pwm=0, buttons=0, charger=0, battery=150,
                                bottom=np.zeros(k % 3, np.uint16), current=np.zeros(2, np.uint8), over_current=0,
                                digital_input=0, analog_input=np.zeros(4, np.uint16))
                writer.write(core, t, store.serialize_cdr(message, state.__msgtype__))
            held = writer.add_connection(f"/{robot.name}/v2v", v2v.__msgtype__, typestore=store)
            for t, seq, speed in zip(robot.held.time_ns.tolist(), robot.held.seq.tolist(), robot.held.speed.tolist()):
                message = v2v(header=header(stamp=stamp(sec=t // NS, nanosec=t % NS), frame_id="radio"), seq=seq,
                              speed=speed)
                writer.write(held, t, store.serialize_cdr(message, v2v.__msgtype__))
    robots = "\n".join(f'[[robots]]\nname = "{r.name}"\ncore = "/{r.name}/sensors/core"\nv2v = "/{r.name}/v2v"\n'
                       for r in recording.robots)
    (tmp_path / "recordings.toml").write_text(f'format = "ros2"\n{robots}\n[[runs]]\npath = "bag"\nlabel = "delay"\n'
                                              f'link = {run.meta["fault"]["link"]}\n')
    import_recordings(tmp_path / "recordings.toml", tmp_path / "imported")
    back = next(iter(Dataset(tmp_path / "imported")))
    for name in ("v", "yaw_rate", "msg_seq", "v_des"):
        assert np.array_equal(getattr(back, name), getattr(run, name)), name
    assert back.gyro is None and back.meta["source"]["pose"] == "dead reckoning from the encoders"


def test_the_index_reader_gives_what_rosbags_reads(runs, tmp_path):
    from rosbags.rosbag2 import Reader

    from qbot_lab.recordings.mcap_index import indexed_messages

    export_runs([("r", runs[1])], tmp_path / "out", "ros2-mcap")
    (file,) = (tmp_path / "out" / "runs" / "r").glob("*.mcap")
    indexed = indexed_messages(file)
    with Reader(file) as reader:
        for connection in reader.connections:
            expected = [(t, bytes(raw)) for _, t, raw in reader.messages(connections=[connection])]
            times, data, starts, lengths = indexed.of(connection.topic)
            got = [(int(t), bytes(data[s: s + n])) for t, s, n in zip(times, starts, lengths)]
            assert got == expected, connection.topic


def test_unlabelled_imports_are_classified_not_evaluated(runs, tmp_path, capsys):
    export_runs([("a", runs[0])], tmp_path / "out", "csv")
    import tomllib

    import tomli_w

    path = tmp_path / "out" / "recordings.toml"
    manifest = tomllib.loads(path.read_text())
    manifest["runs"] = [{k: v for k, v in run.items() if k in ("path", "name")} for run in manifest["runs"]]
    path.write_text(tomli_w.dumps(manifest))
    assert main(["import", str(tmp_path / "out" / "recordings.toml"), "--out", str(tmp_path / "d")]) == 0
    run = next(iter(Dataset(tmp_path / "d")))
    assert run.label == "unlabelled" and run.meta["fault"] == {"name": "unlabelled"}


def _manifest(folder: Path, fmt: str, robots: str, runs: str = '[[runs]]\npath = "run"\n') -> Path:
    path = folder / "recordings.toml"
    path.write_text(f'format = "{fmt}"\n{robots}\n{runs}')
    return path


def _three(fmt: str, **extra) -> str:
    keys = {"ros2": lambda n: f'core = "/{n}/sensors/core"\n', "quarc-mat": lambda n: f'file = "{n}.mat"\n',
            "csv": lambda n: ""}[fmt]
    return "".join(f'[[robots]]\nname = "{n}"\n{keys(n)}' for n in extra.get("names", ("qbot1", "qbot2", "qbot3")))


@pytest.fixture(scope="module")
def exported(runs, tmp_path_factory):
    folder = tmp_path_factory.mktemp("exported")
    for fmt in ("ros2-mcap", "ros2-sqlite", "ros1", "quarc-mat", "csv"):
        export_runs([("run", runs[1])], folder / fmt, fmt)
    return folder


def _copy(exported: Path, fmt: str, tmp_path: Path) -> Path:
    shutil.copytree(exported / fmt, tmp_path / fmt)
    return tmp_path / fmt


def _refused(manifest: Path, out: Path, capsys, *needles: str) -> None:
    assert main(["import", str(manifest), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    assert not out.exists() and not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]


@pytest.mark.parametrize("fmt", ["ros2-mcap", "ros2-sqlite", "ros1"])
def test_a_truncated_bag_is_refused(exported, tmp_path, capsys, fmt):
    folder = _copy(exported, fmt, tmp_path)
    (file,) = [p for p in (folder / "runs").rglob("*") if p.suffix in (".mcap", ".db3", ".bag")]
    os.truncate(file, file.stat().st_size // 2)
    _refused(folder / "recordings.toml", tmp_path / "d", capsys, "cannot be read")


def test_a_missing_topic_and_a_robot_missing_from_the_manifest_are_refused(exported, tmp_path, capsys):
    folder = _copy(exported, "ros2-mcap", tmp_path)
    robots = _three("ros2").replace("/qbot2/sensors/core", "/qbot2/sensors/kore")
    _refused(_manifest(folder, "ros2", robots, '[[runs]]\npath = "runs/run"\n'), tmp_path / "d", capsys,
             "lacks topic /qbot2/sensors/kore")
    robots = _three("ros2", names=("qbot1", "qbot2"))
    _refused(_manifest(folder, "ros2", robots, '[[runs]]\npath = "runs/run"\n'), tmp_path / "d", capsys,
             "holds robot qbot3's topics")
    _refused(_manifest(folder, "ros2", _three("ros2"), '[[runs]]\npath = "runs/run"\nlabel = "fdi"\nlink = 3\n'),
             tmp_path / "d", capsys, "link must be 1..2")
    _refused(_manifest(folder, "ros2", _three("ros2"), '[[runs]]\npath = "runs/run"\nlabel = "fdi"\nonset = -2.0\n'),
             tmp_path / "d", capsys, "onset must not be negative")


def _edit_csv(exported: Path, tmp_path: Path, edit) -> Path:
    folder = _copy(exported, "csv", tmp_path)
    path = folder / "runs" / "run.csv"
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    edit(header, rows)
    path.write_text("\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n")
    return folder / "recordings.toml"


def test_a_counter_glitch_time_going_backwards_and_a_low_rate_are_refused(exported, tmp_path, capsys):
    def glitch(header, rows):
        i = header.index("left")
        rows[400][i] = repr(float(rows[400][i]) + 5000)

    _refused(_edit_csv(exported, tmp_path / "a", glitch), tmp_path / "a" / "d", capsys, "counter jumps")

    def backwards(header, rows):
        i = header.index("time")
        mine = [r for r in rows if r[0] == "qbot2"]
        mine[100][i], mine[101][i] = mine[101][i], mine[100][i]

    _refused(_edit_csv(exported, tmp_path / "b", backwards), tmp_path / "b" / "d", capsys, "goes backwards")

    def sparse(header, rows):
        i = header.index("time")
        rows[:] = [r for r in rows if round(float(r[i]) * 50) % 10 == 0]  # a reading every 0.2 s

    _refused(_edit_csv(exported, tmp_path / "c", sparse), tmp_path / "c" / "d", capsys, "5.0 Hz, below the 10 Hz")


def test_a_mat_file_without_the_named_channels_is_refused(exported, tmp_path, capsys):
    folder = _copy(exported, "quarc-mat", tmp_path)
    robots = _three("quarc-mat") + 'rows = ["time", "right", "left", "stamp", "gyro", "seq", "speed", "x", "y", ' \
        '"heading", "reference"]\n'
    _refused(_manifest(folder, "quarc-mat", robots, '[[runs]]\npath = "runs/run"\n'), tmp_path / "d", capsys,
             "a channel is missing")
    robots = _three("quarc-mat").replace('file = "qbot1.mat"', 'file = "qbot1.mat"\nvariable = "log"')
    _refused(_manifest(folder, "quarc-mat", robots, '[[runs]]\npath = "runs/run"\n'), tmp_path / "d", capsys,
             "has no variable 'log'")


def test_an_existing_folder_is_never_overwritten(exported, tmp_path, capsys):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "keep").write_text("mine")
    assert main(["import", str(exported / "csv" / "recordings.toml"), "--out", str(tmp_path / "d")]) == 2
    assert "exists already" in capsys.readouterr().err and (tmp_path / "d" / "keep").read_text() == "mine"
    assert main(["export", "--data", str(tmp_path / "d"), "--format", "csv", "--out", str(tmp_path / "e")]) == 2
    assert not (tmp_path / "e").exists()


def test_bad_manifests_name_the_problem():
    from qbot_lab.recordings.manifest import read_manifest

    with pytest.raises(RecordingError, match="not found"):
        read_manifest(Path("/nonexistent/recordings.toml"))


@pytest.mark.slow
def test_imported_runs_are_classified_as_the_originals(tmp_path, capsys):
    """The direct path and the MCAP round trip give every run the same decision, and classify writes JSON."""
    from qbot_lab.diagnosis.training.config import TrainingConfig
    from qbot_lab.diagnosis.training.dagger import train

    config = ExperimentConfig()
    generate(tmp_path / "d0", DatasetSpec(config, per_class=6, seed=40))
    tiny = TrainingConfig(history=40, hidden=(32, 32), d0_epochs=2, dagger_epochs=1, rollouts=3, retrain_epochs=1,
                          validation_per_class=1, stride=4)
    train(list(Dataset(tmp_path / "d0")), config, tmp_path / "model", tiny)
    generate(tmp_path / "lab", DatasetSpec(lab_tier(config), per_class=3, seed=41))
    assert main(["export", "--data", str(tmp_path / "lab"), "--format", "ros2-mcap", "--out", str(tmp_path / "x")]) == 0
    assert main(["import", str(tmp_path / "x" / "recordings.toml"), "--out", str(tmp_path / "back")]) == 0
    decisions = []
    for data in ("lab", "back"):
        out = tmp_path / f"{data}.json"
        assert main(["classify", "--model", str(tmp_path / "model"), "--data", str(tmp_path / data),
                     "--out", str(out)]) == 0
        decisions.append([(r["class"], r["member"]) for r in json.loads(out.read_text())["runs"]])
    assert decisions[0] == decisions[1] and len(decisions[0]) == 9
    assert "fdi@" in capsys.readouterr().out
    assert main(["evaluate", "--model", str(tmp_path / "model"), "--data", str(tmp_path / "back")]) == 0
    short = ExperimentConfig().replace(sim={"sample_time": 0.05, "duration": 2.0})
    generate(tmp_path / "fast", DatasetSpec(short, classes=("motor",), per_class=1, seed=1))
    assert main(["classify", "--model", str(tmp_path / "model"), "--data", str(tmp_path / "fast")]) == 2
    assert "sampled every 0.05 s, the model every 0.1 s" in capsys.readouterr().err


def test_mat_v4_logs_are_read_as_v5_are(runs, exported, tmp_path):
    from scipy.io import loadmat, savemat

    folder = _copy(exported, "quarc-mat", tmp_path)
    for path in (folder / "runs" / "run").glob("*.mat"):
        savemat(path, {"data": loadmat(path)["data"]}, format="4")
    import_recordings(folder / "recordings.toml", tmp_path / "d")
    assert_same(runs[1], next(iter(Dataset(tmp_path / "d"))))


def test_the_ros1_index_path_gives_what_rosbags_reads(runs, tmp_path):
    from rosbags.rosbag1 import Reader

    from qbot_lab.recordings.ros import _ros1_indexed

    export_runs([("r", runs[2])], tmp_path / "out", "ros1")
    with Reader(tmp_path / "out" / "runs" / "r.bag") as reader:
        indexed = _ros1_indexed(reader, reader.connections)
        assert indexed is not None
        for connection in reader.connections:
            expected = [(t, bytes(raw)) for _, t, raw in reader.messages(connections=[connection])]
            times, data, starts, lengths = indexed[connection.topic]
            got = [(int(t), bytes(data[s: s + n])) for t, s, n in zip(times, starts, lengths)]
            assert got == expected, connection.topic
