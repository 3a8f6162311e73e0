"""Recordings the tests write with rosbags and mcap, and how to read the traces back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from ferlctl.recordings.writers import Session, write_mcap, write_ros1, write_rosbag2

NAMES = [f"j2s7s300_joint_{i}" for i in range(1, 8)]


FEATURES = ["betweenobjects", "coffee", "laptop", "proxemics"]


def joints_by_trace(path: Path) -> list[np.ndarray]:
    table = pq.read_table(path).to_pandas()
    return [g[NAMES].to_numpy() for _, g in table.groupby("trace", sort=True)]


def make_session(seed: int = 0, traces: int = 3, labels: bool = True) -> Session:
    rng = np.random.default_rng(seed)
    paths = [
        np.cumsum(rng.normal(0, 0.05, (int(rng.integers(5, 12)), 7)), axis=0) + rng.uniform(0, 6, 7)
        for _ in range(traces)
    ]
    return Session(
        paths,
        NAMES,
        hold=4,
        start_labels=[0.9, None, 1.0][:traces] if labels else [],
        end_labels=[None, 0.1, 0.0][:traces] if labels else [],
        objects=[{"laptop": [-0.6, 0.1, 0.0]}, None, None][:traces],
    )


WRITERS = {
    "ros1": lambda p, s: write_ros1(p / "r.bag", s),
    "ros1-angles": lambda p, s: write_ros1(
        p / "r.bag", s, topic="/j2s7s300_driver/out/joint_angles", joint_angles=True
    ),
    "ros2-mcap": lambda p, s: write_rosbag2(p / "r2", s, storage="mcap"),
    "ros2-sqlite3": lambda p, s: write_rosbag2(p / "r2", s, storage="sqlite3"),
    "mcap-cdr": lambda p, s: write_mcap(p / "r.mcap", s, encoding="cdr"),
    "mcap-json": lambda p, s: write_mcap(p / "r.mcap", s, encoding="json"),
}


def written(tmp_path: Path, kind: str, session: Session) -> Path:
    WRITERS[kind](tmp_path, session)
    return next(p for p in tmp_path.iterdir() if p.name.startswith("r"))


def bad_case(tmp_path: Path, name: str) -> tuple[list[object], str]:
    """Build one bad input; return the extra CLI arguments and a fragment the error must contain."""
    session = make_session(seed=2, labels=False)
    if name == "garbage":
        (tmp_path / "r.bag").write_bytes(b"not a bag at all")
        return [tmp_path / "r.bag"], "unknown recording format"
    if name == "missing-topic":
        write_rosbag2(tmp_path / "r2", session)
        return [tmp_path / "r2", "--topic", "/nope"], "no topic /nope"
    if name == "missing-joint":
        write_rosbag2(tmp_path / "r2", session)
        return [tmp_path / "r2", "--joints", "j2s7s300_joint_1,elbow"], "elbow"
    if name == "nan":
        session.traces[1][2, 3] = np.nan
        write_mcap(tmp_path / "r.mcap", session)
        return [tmp_path / "r.mcap"], "non-finite"
    if name == "one-state":
        session.traces[1] = session.traces[1][:1]
        write_mcap(tmp_path / "r.mcap", session)
        return [tmp_path / "r.mcap"], "single state"
    if name == "label-out-of-range":
        session.start_labels = [1.5]
        write_mcap(tmp_path / "r.mcap", session)
        return [tmp_path / "r.mcap"], "outside [0, 1]"
    if name == "start-without-end":
        write_mcap(tmp_path / "r.mcap", session)
        times, _, _events = session.timeline()
        seg = tmp_path / "s.csv"
        seg.write_text(f"trace,start_ns,end_ns\n0,{times[-1] + 10**9},{times[-1] + 2 * 10**9}\n")
        return [tmp_path / "r.mcap", "--segments", seg], "holds no joint samples"
    if name == "unknown-units":
        from rosbags.rosbag1 import Writer
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        store = get_typestore(Stores.ROS1_NOETIC)
        store.register(get_types_from_msg("float64 a\nfloat64 b\n", "lab_msgs/msg/Arm"))
        with Writer(tmp_path / "r.bag") as writer:
            conn = writer.add_connection("/arm", "lab_msgs/msg/Arm", typestore=store)
            for i in range(3):
                msg = store.types["lab_msgs/msg/Arm"](a=float(i), b=0.0)
                writer.write(conn, 10**9 * (i + 1), store.serialize_ros1(msg, "lab_msgs/msg/Arm"))
        return [tmp_path / "r.bag", "--topic", "/arm", "--fields", "a,b"], "--units"
    raise AssertionError(name)
