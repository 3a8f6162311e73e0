"""A toy URDF, recorded frames of the shared arrays, and traces written for the states stage."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from tests.conftest import load_arrays

FEATURES = ["betweenobjects", "coffee", "laptop", "proxemics"]


TOY_URDF = """<?xml version="1.0"?>
<robot name="toy">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="tool"/>
  <joint name="yaw" type="revolute">
    <parent link="base"/><child link="a"/><origin xyz="0 0 0.3" rpy="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <joint name="lift" type="prismatic">
    <parent link="a"/><child link="b"/><origin xyz="0.1 0 0" rpy="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <joint name="wrist" type="continuous">
    <parent link="b"/><child link="c"/><origin xyz="0 0.2 0.05" rpy="0.1 -0.4 0.7"/><axis xyz="0.6 0 0.8"/>
  </joint>
  <joint name="mount" type="fixed">
    <parent link="c"/><child link="tool"/><origin xyz="0 0 0.12" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
"""


def recorded(feature: str) -> np.ndarray:
    return np.concatenate(load_arrays(f"traces_{feature}"))


def write_traces(path: Path, joints: list[str], q: np.ndarray, objects: dict[str, list[float]] | None = None) -> None:
    """One trace of joint angles ``q`` as a traces artefact with the metadata ``ferlctl ingest`` writes."""
    n = len(q)
    table = pa.table(
        {
            "trace": pa.array(np.zeros(n, np.int32)),
            "step": pa.array(np.arange(n, dtype=np.int32)),
            "log_time_ns": pa.array(np.arange(n, dtype=np.int64) * 100_000_000),
            "header_time_ns": pa.array([None] * n, pa.int64()),
            **{j: pa.array(q[:, i]) for i, j in enumerate(joints)},
        }
    )
    dataset = {
        "schema": "ferlctl.traces", "schema_version": 1, "kind": "traces", "order": "increasing",
        "order_source": "default", "joints": joints, "units": "rad", "time_basis": "log", "topics": ["/joint_states"],
        "trim_threshold_rad": 0.001, "objects": list(objects or {}), "trace_count": 1, "state_count": n,
    }  # fmt: skip
    trace = {
        "trace": 0, "source": str(path), "source_index": 0, "source_trace": 0, "states": n, "start_ns": 0,
        "end_ns": (n - 1) * 100_000_000, "duration_s": (n - 1) * 0.1, "start_label": None, "end_label": None,
        "trimmed_start": 0, "trimmed_end": 0, "objects": objects or {},
    }  # fmt: skip
    record = {"stage": "ingest", "ferlctl_version": "0.1.0", "inputs": [], "parameters": {}}
    meta = {
        f"ferlctl.{k}".encode(): json.dumps(v).encode()
        for k, v in (("dataset", dataset), ("traces", [trace]), ("provenance", record))
    }
    pq.write_table(table.replace_schema_metadata(meta), path)
