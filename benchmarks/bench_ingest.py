"""Ingest throughput on a generated one-hour 100 Hz JointState recording (360,000 messages).

Compared in the same run with the plain per-message loop (rosbags AnyReader + deserialize) and
with rosbags merely iterating the raw records (the ceiling for any reader built on it).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from ferlctl.recordings import IngestOptions, ingest
from ferlctl.recordings.writers import Session, write_mcap, write_ros1, write_rosbag2

MESSAGES = 360_000
NAMES = [f"j2s7s300_joint_{i}" for i in range(1, 8)]


def _baseline(path: Path) -> tuple[float, float]:
    """Seconds for AnyReader + deserialize into positions, and for raw iteration alone."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    with AnyReader([path], default_typestore=store) as reader:
        conns = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/JointState"]
        start = time.perf_counter()
        rows = [reader.deserialize(raw, c.msgtype).position for c, _, raw in reader.messages(connections=conns)]
        np.asarray(rows)
        per_message = time.perf_counter() - start
        start = time.perf_counter()
        for _ in reader.messages(connections=conns):
            pass
        raw_only = time.perf_counter() - start
    return per_message, raw_only


def run() -> None:
    """Print messages/s per container for ferlctl, the per-message baseline and raw iteration."""
    rng = np.random.default_rng(0)
    trace = np.cumsum(rng.normal(0, 0.001, (MESSAGES, 7)), axis=0) + 3.0
    session = Session([trace], NAMES, rate_hz=100.0, hold=0)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        recordings = {"ROS1 bag": root / "hour.bag", "ROS2 (mcap)": root / "hour2", "plain MCAP": root / "hour.mcap"}
        start = time.perf_counter()
        write_ros1(recordings["ROS1 bag"], session, annotations=False)
        write_rosbag2(recordings["ROS2 (mcap)"], session, annotations=False)
        write_mcap(recordings["plain MCAP"], session, annotations=False)
        print(f"generated 3 x {MESSAGES:,} messages in {time.perf_counter() - start:.0f} s")
        print(f"{'container':<14}{'ferlctl':>14}{'per-message':>14}{'raw iterate':>14}{'speed-up':>10}")
        for label, path in recordings.items():
            start = time.perf_counter()
            result = ingest([path], IngestOptions(trim=0.0))
            ours = time.perf_counter() - start
            assert result.table.num_rows == MESSAGES
            per_message, raw_only = _baseline(path)
            print(
                f"{label:<14}{MESSAGES / ours:>12,.0f}/s{MESSAGES / per_message:>12,.0f}/s"
                f"{MESSAGES / raw_only:>12,.0f}/s{per_message / ours:>9.1f}x"
            )
