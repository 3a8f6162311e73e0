"""Recordings: ROS1/rosbag2/MCAP back-ends, segmentation and the ingest stage; writers for generated data."""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = [
    "Correction",
    "CorrectionOptions",
    "FieldSpec",
    "IngestOptions",
    "IngestResult",
    "Recording",
    "Session",
    "TopicData",
    "TopicInfo",
    "detect_format",
    "expand_inputs",
    "ingest",
    "open_recording",
    "read_correction",
    "write_correction",
    "write_mcap",
    "write_ros1",
    "write_rosbag2",
]
__getattr__ = lazy(
    __name__,
    {
        "FieldSpec": "options",
        "IngestOptions": "options",
        "IngestResult": "dataset",
        "Recording": "base",
        "Session": "writers",
        "TopicData": "base",
        "TopicInfo": "base",
        "detect_format": "containers",
        "expand_inputs": "containers",
        "ingest": "dataset",
        "open_recording": "containers",
        "write_mcap": "writers",
        "write_ros1": "writers",
        "write_rosbag2": "writers",
        "Correction": "corrections",
        "CorrectionOptions": "options",
        "read_correction": "corrections",
        "write_correction": "corrections",
    },
)
