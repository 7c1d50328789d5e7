"""ROS recordings: ROS 1 bags and ROS 2 bags (SQLite3 or MCAP), read and written with the ``rosbags`` library
(pure Python, no ROS install).

A Kobuki base (the QBot 2e's) publishes ``kobuki_msgs/SensorState`` (ROS 2: ``kobuki_ros_interfaces/msg/
SensorState``) at about 50 Hz: uint16 wheel encoder counts and a uint16 millisecond stamp, both wrapping at 65536;
its gyro as ``sensor_msgs/Imu`` and its odometry as ``nav_msgs/Odometry``. The V2V messages a robot follows are a
lab's own; this project's are ``qbot_lab_msgs/msg/V2VSpeed`` (header stamped at arrival, the sender's ``seq``, the
``speed`` in m/s). ``rosbags`` lacks the Kobuki and V2V types, so they are registered here from their definitions
(kobuki_msgs ``SensorState.msg``, yujinrobot/kobuki).

Decoding and encoding thousands of small messages a run one by one in Python is slow (about 20 us each), so the
four types are read and written in place: each message's fields sit at offsets fixed by its header's string
lengths (:func:`_offsets`, CDR's alignment or ROS 1's packing), gathered for all messages at once with numpy. The
first message of every topic is also decoded by ``rosbags`` and compared, so a layout that differs from these
definitions is refused, not misread.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.recordings.recording import (NS, Encoders, Messages, Recording, RecordingError, RobotRecording, Series,
                                           hardware_times, values_at)

__all__ = ["ROS1", "ROS2", "topics_for", "read_bag", "write_bag"]

ROS1, ROS2 = "ros1", "ros2"

_SENSOR_STATE = """\
{header} header
uint16 time_stamp
uint8 bumper
uint8 wheel_drop
uint8 cliff
uint16 left_encoder
uint16 right_encoder
int8 left_pwm
int8 right_pwm
uint8 buttons
uint8 charger
uint8 battery
uint16[] bottom
uint8[] current
uint8 over_current
uint16 digital_input
uint16[] analog_input
"""
_V2V = "{header} header\nuint32 seq\nfloat64 speed\n"
#: The message types, per ROS version.
TYPES = {
    ROS1: {"core": "kobuki_msgs/msg/SensorState", "imu": "sensor_msgs/msg/Imu", "odom": "nav_msgs/msg/Odometry",
           "v2v": "qbot_lab_msgs/msg/V2VSpeed"},
    ROS2: {"core": "kobuki_ros_interfaces/msg/SensorState", "imu": "sensor_msgs/msg/Imu",
           "odom": "nav_msgs/msg/Odometry", "v2v": "qbot_lab_msgs/msg/V2VSpeed"},
}


def topics_for(robot: str, version: str) -> dict[str, str]:
    """A robot's topics as the Kobuki driver names them, in the robot's namespace."""
    base = "mobile_base/sensors" if version == ROS1 else "sensors"
    return {"core": f"/{robot}/{base}/core", "imu": f"/{robot}/{base}/imu_data", "odom": f"/{robot}/odom",
            "v2v": f"/{robot}/v2v"}


@functools.cache
def _typestore(version: str):
    """The ROS version's standard types and the two registered here (made once: its codecs are generated)."""
    try:
        import mcap  # noqa: F401  (the MCAP index reader's)
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    except ModuleNotFoundError as exc:
        raise RecordingError(f"ROS bags need the {exc.name} library: pip install 'qbot_lab[ros]'") from None

    store = get_typestore(Stores.ROS1_NOETIC if version == ROS1 else Stores.ROS2_HUMBLE)
    header = "Header" if version == ROS1 else "std_msgs/Header"
    types = {}
    types.update(get_types_from_msg(_SENSOR_STATE.format(header=header), TYPES[version]["core"]))
    types.update(get_types_from_msg(_V2V.format(header=header), TYPES[version]["v2v"]))
    store.register(types)
    return store


def _gather(data: np.ndarray, at: np.ndarray, dtype: str) -> np.ndarray:
    """Values of ``dtype`` read at byte offsets ``at`` of ``data`` (uint8)."""
    size = np.dtype(dtype).itemsize
    return data[at[:, None] + np.arange(size)].copy().view(dtype).ravel()


def _offsets(kind: str, version: str, data: np.ndarray, starts: np.ndarray) -> dict[str, tuple[np.ndarray, str]]:
    """Byte offsets in ``data`` and types of the fields read of ``kind`` messages starting at ``starts``."""
    cdr = version == ROS2
    base = starts + 4 if cdr else starts  # CDR: a 4-byte encapsulation header; alignment counts from after it

    def align(p, n):
        return (p + n - 1) // n * n if cdr else p

    head = 0 if cdr else 4  # ROS 1's header begins with a uint32 seq
    frame = _gather(data, base + head + 8, "<u4").astype(np.int64)
    p = head + 12 + frame
    fields = {"sec": (base + head, "<i4" if cdr else "<u4"), "nsec": (base + head + 4, "<u4")}
    if kind == "core":
        p = align(p, 2)
        left = align(p + 5, 2)
        fields.update(stamp=(base + p, "<u2"), left=(base + left, "<u2"), right=(base + left + 2, "<u2"))
    elif kind == "imu":
        fields.update(gyro=(base + align(p, 8) + 120, "<f8"))
    elif kind == "odom":
        p = align(p, 4)
        child = _gather(data, base + p, "<u4").astype(np.int64)
        q = align(p + 4 + child, 8)
        fields.update(x=(base + q, "<f8"), y=(base + q + 8, "<f8"), qz=(base + q + 40, "<f8"),
                      qw=(base + q + 48, "<f8"))
    elif kind == "v2v":
        p = align(p, 4)
        fields.update(seq=(base + p, "<u4"), speed=(base + align(p + 4, 8), "<f8"))
    return fields


def _generic(message: Any, kind: str) -> dict[str, float]:
    """The fields :func:`_offsets` reads, from a message ``rosbags`` decoded (for the check)."""
    out = {"sec": message.header.stamp.sec, "nsec": message.header.stamp.nanosec}
    if kind == "core":
        out.update(stamp=message.time_stamp, left=message.left_encoder, right=message.right_encoder)
    elif kind == "imu":
        out.update(gyro=message.angular_velocity.z)
    elif kind == "odom":
        pose = message.pose.pose
        out.update(x=pose.position.x, y=pose.position.y, qz=pose.orientation.z, qw=pose.orientation.w)
    elif kind == "v2v":
        out.update(seq=message.seq, speed=message.speed)
    return out


def _decode(data: np.ndarray, starts: np.ndarray, lengths: np.ndarray, kind: str, version: str, store, msgtype: str,
            what: str) -> dict[str, np.ndarray]:
    """The fields of every message of one topic (payloads at ``starts`` in ``data``), read in place; checked
    against ``rosbags`` on the first."""
    try:
        if version == ROS2 and not np.all(data[starts + 1] == 1):
            raise IndexError("not little-endian CDR")
        fields = {name: _gather(data, at, dtype) for name, (at, dtype) in _offsets(kind, version, data, starts).items()}
        first = bytes(data[starts[0]: starts[0] + lengths[0]])
        expected = _generic((store.deserialize_ros1 if version == ROS1 else store.deserialize_cdr)(first, msgtype),
                            kind)
    except (IndexError, ValueError, AttributeError, KeyError, TypeError) as exc:
        raise RecordingError(f"{what}: its {msgtype} messages cannot be read ({exc})") from None
    if any(fields[name][0] != value for name, value in expected.items()):
        raise RecordingError(f"{what}: its messages are not laid out as {msgtype} (another definition of the type)")
    return fields


def _storage_file(path: Path) -> Path:
    """A ROS 2 bag folder's one storage file (its ``metadata.yaml`` says nothing the file does not, and parsing it
    costs more than the messages), or ``path`` itself."""
    if path.is_dir():
        files = sorted(path.glob("*.mcap")) + sorted(path.glob("*.db3"))
        if len(files) == 1:
            return files[0]
    return path


def _raw_messages(path: Path, version: str, topics: list[str]) -> tuple[dict[str, str], dict[str, tuple]]:
    """The bag's topics (topic -> message type), and for each of ``topics`` present: (receive times in ns,
    payload bytes as uint8, payload starts, payload lengths). Indexed MCAP files and ROS 1 bags are located by
    their index (:mod:`.mcap_index`, :func:`_ros1_indexed`), any other bag read through ``rosbags``."""
    if path.suffix == ".mcap":
        from qbot_lab.recordings.mcap_index import indexed_messages

        indexed = indexed_messages(path)
        if indexed is not None:
            return indexed.topics, {t: indexed.of(t) for t in topics if t in indexed.topics}
    if version == ROS1:
        from rosbags.rosbag1 import Reader
    else:
        from rosbags.rosbag2 import Reader
    with Reader(path) as reader:
        present = {c.topic: c for c in reader.connections}
        if version == ROS1:
            indexed = _ros1_indexed(reader, [present[t] for t in topics if t in present])
            if indexed is not None:
                return {t: c.msgtype for t, c in present.items()}, indexed
        raws: dict[str, list] = {t: [] for t in topics if t in present}
        times: dict[str, list] = {t: [] for t in raws}
        for connection, stamp, raw in reader.messages(connections=[present[t] for t in raws]):
            raws[connection.topic].append(raw)
            times[connection.topic].append(stamp)
    out = {}
    for topic, messages in raws.items():
        lengths = np.fromiter((len(r) for r in messages), dtype=np.int64, count=len(messages))
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        out[topic] = (np.asarray(times[topic], dtype=np.int64), np.frombuffer(b"".join(messages), np.uint8),
                      starts, lengths)
    return {t: c.msgtype for t, c in present.items()}, out


def _ros1_indexed(reader, connections) -> dict[str, tuple] | None:
    """The messages of ``connections`` of an open ROS 1 bag located by its index (each message's chunk and offset,
    which ``rosbags`` has read), every chunk decompressed once and the records' lengths gathered with numpy (ROS 1
    bag format 2.0: a message data record is its header's length, the header, the data's length, the data).
    None where a record is not laid out as the first one (then ``rosbags`` reads them one by one)."""
    try:
        chunks, buffers, base = {}, [], 0
        located = {}
        for connection in connections:
            entries = reader.indexes[connection.id]
            times = np.fromiter((e.time for e in entries), np.int64, len(entries))
            positions = [e.chunk_pos for e in entries]
            for position in dict.fromkeys(positions):
                if position not in chunks:
                    chunk = reader.chunks[position]
                    reader.bio.seek(chunk.datapos)
                    data = chunk.decompressor(reader.bio.read(chunk.datasize))
                    chunks[position] = base
                    buffers.append(data)
                    base += len(data)
            offsets = np.fromiter((e.offset for e in entries), np.int64, len(entries))
            located[connection.topic] = (times, np.fromiter((chunks[p] for p in positions), np.int64, len(entries))
                                         + offsets)
    except (AttributeError, KeyError, TypeError):  # another rosbags version: read record by record
        return None
    data = np.frombuffer(b"".join(buffers), dtype=np.uint8)
    out = {}
    for topic, (times, at) in located.items():
        if not at.size:
            out[topic] = (times, data, at, at)
            continue
        header = _gather(data, at, "<u4").astype(np.int64)
        first = bytes(data[at[0] + 4: at[0] + 4 + header[0]])
        op = first.find(b"op=\x02")  # the field's 4-byte length precedes "op="
        if op < 4 or np.any(header != header[0]) or np.any(data[at + 4 + op + 3] != 0x02):
            return None
        lengths = _gather(data, at + 4 + header, "<u4").astype(np.int64)
        out[topic] = (times, data, at + 8 + header, lengths)
    return out


def read_bag(path: Path, version: str, robots: list[dict[str, Any]], reference: str | None,
             clock: str) -> tuple[Recording, int]:
    """The recording in one bag: a ROS 1 ``.bag``, or a ROS 2 bag (its folder, or a bare ``.mcap`` / ``.db3``).
    ``robots`` are the manifest's entries (name and topics: ``core``, and optionally ``imu``, ``v2v``, ``odom``;
    ``counter_modulus``, default 65536: the Kobuki's uint16 counters);
    ``clock`` is ``"hardware"`` (the base's stamps, aligned to the receive times) or ``"receive"``. Returns the
    recording and the count of messages read."""
    store = _typestore(version)
    wanted = {}
    for robot in robots:
        for kind in ("core", "imu", "odom", "v2v"):
            if robot.get(kind):
                wanted[robot[kind]] = (robot["name"], kind)
    if reference:
        wanted[reference] = ("", "reference")
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"bag {path} not found")
    try:
        present, raw = _raw_messages(_storage_file(path), version, list(wanted))
    except Exception as exc:  # rosbags', mcap's and the storage libraries' errors: a truncated or corrupt bag
        raise RecordingError(f"bag {path} cannot be read ({type(exc).__name__}: "
                             f"{exc or 'it ends early: truncated'})") from None
    missing = [t for t in wanted if t not in present]
    if missing:
        raise RecordingError(f"bag {path} lacks topic {missing[0]} (it has: {', '.join(sorted(present))})")
    strays = sorted({t.split("/")[1] for t in present if t.endswith("/core")} - {r["name"] for r in robots})
    if strays:
        raise RecordingError(f"bag {path} holds robot {strays[0]}'s topics, but the manifest lists only "
                             f"{', '.join(r['name'] for r in robots)}")
    count, decoded = 0, {}
    for topic, (_, kind) in wanted.items():
        times, data, starts, lengths = raw.get(topic, (np.zeros(0, np.int64), None, None, None))
        if not len(times):
            raise RecordingError(f"bag {path}: topic {topic} holds no messages")
        kind = "v2v" if kind == "reference" else kind
        if present[topic] != TYPES[version][kind]:
            raise RecordingError(f"bag {path}: topic {topic} carries {present[topic]}, expected {TYPES[version][kind]}")
        decoded[topic] = _decode(data, starts, lengths, kind, version, store, present[topic],
                                 f"bag {path}, topic {topic}")
        decoded[topic]["receive"] = times
        count += len(times)
    recorded = []
    for robot in robots:
        core = decoded[robot["core"]]
        receive = core["receive"]
        time_ns = hardware_times(receive, core["stamp"], 65536, 1_000_000, f"bag {path}, topic {robot['core']}") \
            if clock == "hardware" else receive
        encoders = Encoders(time_ns=time_ns, left=core["left"].astype(np.int64), right=core["right"].astype(np.int64),
                            modulus=robot.get("counter_modulus", 65536), clock=clock)
        streams: dict[str, Any] = {}
        if robot.get("imu"):
            imu = decoded[robot["imu"]]
            streams["gyro"] = Series(imu["receive"], imu["gyro"])
        if robot.get("v2v"):
            v2v = decoded[robot["v2v"]]
            streams["held"] = Messages(v2v["receive"], v2v["seq"].astype(np.int64), v2v["speed"])
        if robot.get("odom"):
            odom = decoded[robot["odom"]]
            heading = 2.0 * np.arctan2(odom["qz"], odom["qw"])
            streams["pose"] = Series(odom["receive"], np.stack([odom["x"], odom["y"],
                                                                np.arctan2(np.sin(heading), np.cos(heading))], 1))
        recorded.append(RobotRecording(name=robot["name"], encoders=encoders, **streams))
    ref = decoded[reference] if reference else None
    return Recording(robots=tuple(recorded), reference=Series(ref["receive"], ref["speed"]) if ref else None,
                     source={"format": version, "file": Path(path).name}), count


def _template(store, kind: str, version: str, msgtype: str, frame: str) -> bytes:
    """One serialised message of ``kind`` with zeros everywhere but the frame ids."""
    module = store.types
    time_type = module["builtin_interfaces/msg/Time"]
    header_type = module["std_msgs/msg/Header"]
    stamp = time_type(sec=0, nanosec=0)
    header = header_type(seq=0, stamp=stamp, frame_id=frame) if version == ROS1 else \
        header_type(stamp=stamp, frame_id=frame)
    vector, zeros = module["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0), np.zeros(9)
    quaternion = module["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    if kind == "core":
        message = module[msgtype](header=header, time_stamp=0, bumper=0, wheel_drop=0, cliff=0, left_encoder=0,
                                  right_encoder=0, left_pwm=0, right_pwm=0, buttons=0, charger=0, battery=160,
                                  bottom=np.zeros(3, np.uint16), current=np.zeros(2, np.uint8), over_current=0,
                                  digital_input=0, analog_input=np.zeros(4, np.uint16))
    elif kind == "imu":
        message = module[msgtype](header=header, orientation=quaternion, orientation_covariance=zeros,
                                  angular_velocity=vector, angular_velocity_covariance=zeros,
                                  linear_acceleration=vector, linear_acceleration_covariance=zeros)
    elif kind == "odom":
        point = module["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0)
        pose = module["geometry_msgs/msg/PoseWithCovariance"](
            pose=module["geometry_msgs/msg/Pose"](position=point, orientation=quaternion), covariance=np.zeros(36))
        twist = module["geometry_msgs/msg/TwistWithCovariance"](
            twist=module["geometry_msgs/msg/Twist"](linear=vector, angular=vector), covariance=np.zeros(36))
        message = module[msgtype](header=header, child_frame_id="base_footprint", pose=pose, twist=twist)
    else:
        message = module[msgtype](header=header, seq=0, speed=0.0)
    serialize = store.serialize_ros1 if version == ROS1 else store.serialize_cdr
    return bytes(serialize(message, msgtype))


def _encode(store, kind: str, version: str, msgtype: str, frame: str, stamp_ns: np.ndarray,
            values: dict[str, np.ndarray]) -> list[bytes]:
    """Messages of ``kind`` with header stamps ``stamp_ns`` and ``values`` patched in place into a template."""
    template = np.frombuffer(_template(store, kind, version, msgtype, frame), dtype=np.uint8)
    rows = np.tile(template, (len(stamp_ns), 1))
    data = rows.ravel()
    starts = np.arange(len(stamp_ns)) * len(template)
    values = {"sec": stamp_ns // NS, "nsec": stamp_ns % NS, **values}
    for name, (at, dtype) in _offsets(kind, version, data, starts).items():
        if name in values:
            size = np.dtype(dtype).itemsize
            encoded = np.asarray(values[name]).astype(dtype).view(np.uint8).reshape(-1, size)
            data[at[:, None] + np.arange(size)] = encoded
    return [row.tobytes() for row in rows]


def write_bag(recording: Recording, path: Path, version: str, storage: str = "mcap") -> dict[str, Any]:
    """Write ``recording`` as one bag at ``path`` (ROS 1: a ``.bag`` file; ROS 2: a bag folder, ``storage``
    ``"mcap"`` or ``"sqlite3"``), every message stamped at its arrival; returns the manifest's robot entries."""
    store = _typestore(version)
    entries, streams = [], []
    for robot in recording.robots:
        topics = topics_for(robot.name, version)
        enc = robot.encoders
        stamp_ms = (enc.time_ns - enc.time_ns[0]) // 1_000_000 % 65536
        streams.append((topics["core"], "core", enc.time_ns,
                        {"stamp": stamp_ms, "left": enc.left % 65536, "right": enc.right % 65536}))
        entry = {"name": robot.name, "core": topics["core"]}
        if robot.gyro is not None:  # published with every sensor packet, as the Kobuki does
            gyro = values_at(enc.time_ns, robot.gyro.time_ns, robot.gyro.values)
            streams.append((topics["imu"], "imu", enc.time_ns, {"gyro": gyro}))
            entry["imu"] = topics["imu"]
        if robot.pose is not None:
            heading = robot.pose.values[:, 2]
            streams.append((topics["odom"], "odom", robot.pose.time_ns,
                            {"x": robot.pose.values[:, 0], "y": robot.pose.values[:, 1], "qz": np.sin(0.5 * heading),
                             "qw": np.cos(0.5 * heading)}))
            entry["odom"] = topics["odom"]
        if robot.held is not None:
            streams.append((topics["v2v"], "v2v", robot.held.time_ns,
                            {"seq": robot.held.seq, "speed": robot.held.speed}))
            entry["v2v"] = topics["v2v"]
        entries.append(entry)
    if recording.reference is not None:
        ref = recording.reference
        streams.append(("/reference", "v2v", ref.time_ns, {"seq": np.arange(len(ref.time_ns)), "speed": ref.values}))
    if version == ROS1:
        from rosbags.rosbag1 import Writer

        writer = Writer(Path(path))
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
        writer = Writer(Path(path), version=9, storage_plugin=plugin)
    with writer:
        for topic, kind, stamp_ns, values in streams:
            msgtype = TYPES[version][kind]
            connection = writer.add_connection(topic, msgtype, typestore=store)
            frame = {"core": "base_link", "imu": "gyro_link", "odom": "odom", "v2v": "base_link"}[kind]
            for stamp, raw in zip(stamp_ns.tolist(), _encode(store, kind, version, msgtype, frame, stamp_ns, values)):
                writer.write(connection, stamp, raw)
    return {"robots": entries, "reference": "/reference" if recording.reference is not None else None}
