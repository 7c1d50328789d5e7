"""An MCAP file's messages located by its index, all at once.

Readers in Python walk an MCAP file record by record, about 10 us a message; a platoon run of 50 s holds some
15,000. An indexed MCAP file (what ``rosbags`` and ``ros2 bag record`` write) says where every message is: its
summary lists the chunks, and each chunk's message-index records give every message's log time and offset in the
chunk. So the ``mcap`` library reads the summary and this module gathers the offsets with numpy (MCAP format
specification: Chunk, Message Index and Message records).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

__all__ = ["IndexedMessages", "indexed_messages"]

_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, record length, channel id, sequence, log time, publish time


class IndexedMessages:
    """Every message of an indexed MCAP file: ``topics`` (topic -> message type), and per topic the log times
    (int64 ns), the start of each message's payload in ``data`` (uint8, the chunks' records back to back) and its
    length."""

    def __init__(self, topics: dict[str, str], data: np.ndarray, per_topic: dict[str, tuple]):
        self.topics, self.data, self._per_topic = topics, data, per_topic

    def of(self, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(log times in ns, ``data``, payload starts, payload lengths) of ``topic``'s messages, in log-time
        order."""
        times, starts, lengths = self._per_topic.get(topic, (np.zeros(0, np.int64),) * 3)
        return times, self.data, starts, lengths


def _decompress(records: bytes, compression: str, size: int) -> bytes:
    if compression == "":
        return records
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(records, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(records)
    raise ValueError(f"unknown MCAP chunk compression {compression!r}")


def indexed_messages(path: Path) -> IndexedMessages | None:
    """The messages of the MCAP file at ``path`` located by its index; None where it has no summary or chunk
    index (then a record-by-record reader must do). A truncated or corrupt file raises."""
    from mcap.reader import make_reader

    with open(path, "rb") as handle:
        summary = make_reader(handle).get_summary()
        if summary is None or not summary.chunk_indexes:
            return None
        channels = summary.channels
        topics = {c.topic: summary.schemas[c.schema_id].name for c in channels.values() if c.schema_id in
                  summary.schemas}
        buffers, offsets, base = [], {cid: [] for cid in channels}, 0
        for index in summary.chunk_indexes:
            handle.seek(index.chunk_start_offset + 9 + 8 + 8 + 8 + 4)  # opcode, length, times, sizes, crc
            (name_length,) = struct.unpack("<I", handle.read(4))
            compression = handle.read(name_length).decode()
            (records_length,) = struct.unpack("<Q", handle.read(8))
            records = _decompress(handle.read(records_length), compression, index.uncompressed_size)
            if len(records) != index.uncompressed_size:
                raise ValueError(f"chunk at byte {index.chunk_start_offset} is truncated")
            for cid, at in index.message_index_offsets.items():
                handle.seek(at)
                opcode, length = struct.unpack("<BQ", handle.read(9))
                content = handle.read(length)
                if opcode != 0x07 or len(content) != length:
                    raise ValueError(f"message index at byte {at} is corrupt")
                (count,) = struct.unpack_from("<I", content, 2)
                pairs = np.frombuffer(content, dtype="<u8", count=count // 8, offset=6).reshape(-1, 2)
                offsets.setdefault(cid, []).append((pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64) + base))
            buffers.append(records)
            base += len(records)
    data = np.frombuffer(b"".join(buffers), dtype=np.uint8)
    per_topic = {}
    for cid, parts in offsets.items():
        if not parts or cid not in channels:
            continue
        times = np.concatenate([p[0] for p in parts])
        at = np.concatenate([p[1] for p in parts])
        order = np.argsort(times, kind="stable")
        times, at = times[order], at[order]
        if at.size and (np.any(data[at] != 0x05) or at.max() + _MESSAGE_HEAD > len(data)):
            raise ValueError("a message index points outside its chunk's messages")
        length = data[at[:, None] + 1 + np.arange(8)].copy().view("<u8").ravel().astype(np.int64)
        per_topic[channels[cid].topic] = (times, at + _MESSAGE_HEAD, length - (_MESSAGE_HEAD - 9))
    return IndexedMessages(topics, data, per_topic)
