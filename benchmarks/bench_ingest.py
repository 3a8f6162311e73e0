"""Ingest throughput on a generated 100 Hz JointState recording of 20 minutes (120,000 messages).

Compared in the same run with the plain per-message loop (rosbags AnyReader + deserialize) and
with rosbags merely iterating the raw records (the ceiling for any reader built on it). Once each:
the rates hardly change with the recording's length (an hour measured the same), which keeps the
suite at a fraction of a minute, most of it writing the recordings.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.table import Row
from ferlctl.recordings import IngestOptions, ingest
from ferlctl.recordings.writers import Session, write_mcap, write_ros1, write_rosbag2

MESSAGES = 120_000
NAMES = [f"j2s7s300_joint_{i}" for i in range(1, 8)]


def _baseline(path: Path) -> tuple[float, float]:
    """Seconds for AnyReader + deserialize into positions, and for raw iteration alone."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    with AnyReader([path], default_typestore=store) as reader:
        conns = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/JointState"]
        start = time.process_time()
        rows = [reader.deserialize(raw, c.msgtype).position for c, _, raw in reader.messages(connections=conns)]
        np.asarray(rows)
        per_message = time.process_time() - start
        start = time.process_time()
        for _ in reader.messages(connections=conns):
            pass
        raw_only = time.process_time() - start
    return per_message, raw_only


def run() -> list[Row]:
    """Messages/s per container for ferlctl, beside the per-message baseline and raw iteration."""
    rng = np.random.default_rng(0)
    trace = np.cumsum(rng.normal(0, 0.001, (MESSAGES, 7)), axis=0) + 3.0
    session = Session([trace], NAMES, rate_hz=100.0, hold=0)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        recordings = {"ROS1 bag": root / "hour.bag", "ROS2 (mcap)": root / "hour2", "plain MCAP": root / "hour.mcap"}
        write_ros1(recordings["ROS1 bag"], session, annotations=False)
        write_rosbag2(recordings["ROS2 (mcap)"], session, annotations=False)
        write_mcap(recordings["plain MCAP"], session, annotations=False)
        for label, path in recordings.items():
            start = time.process_time()
            result = ingest([path], IngestOptions(trim=0.0))
            ours = time.process_time() - start
            assert result.table.num_rows == MESSAGES
            per_message, raw_only = _baseline(path)
            figure = f"ingest {label}, {MESSAGES:,} JointState msgs"
            rows.append(
                Row(
                    "ingest",
                    figure,
                    MESSAGES / ours,
                    "msgs/s",
                    "rosbags AnyReader + deserialize",
                    MESSAGES / per_message,
                )
            )
            rows.append(
                Row("ingest", figure, MESSAGES / ours, "msgs/s", "rosbags raw iteration (ceiling)", MESSAGES / raw_only)
            )
    return rows
