"""Recordings: ROS1/rosbag2/MCAP back-ends, segmentation and the ingest stage; the writer of generated data.

``registry`` holds the table of back-ends (``ros1``, ``rosbag2``, ``mcap_file``): each recognises its
container by content and reads intact input through the field's library (rosbags, mcap), falling back
to our scanners (``ros1_scan``, ``sqlite3_scan``, ``mcap_scan``) to locate damage and to salvage.
"""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = [
    "Correction",
    "CorrectionOptions",
    "CorrectionSession",
    "CorrectionsArtefact",
    "FieldSpec",
    "IngestOptions",
    "IngestResult",
    "Recording",
    "Session",
    "TopicData",
    "TopicInfo",
    "corrections_artefact",
    "detect_format",
    "expand_inputs",
    "ingest",
    "load_correction",
    "open_recording",
    "read_correction",
    "read_corrections",
    "write_correction",
    "write_mcap",
    "write_recording",
    "write_ros1",
    "write_rosbag2",
]
__getattr__ = lazy(
    __name__,
    {
        "FieldSpec": "options",
        "IngestOptions": "options",
        "IngestResult": "ingest_stage",
        "Recording": "recording",
        "Session": "writers",
        "TopicData": "recording",
        "TopicInfo": "recording",
        "detect_format": "registry",
        "expand_inputs": "registry",
        "ingest": "ingest_stage",
        "open_recording": "registry",
        "write_mcap": "writers",
        "write_ros1": "writers",
        "write_rosbag2": "writers",
        "Correction": "corrections",
        "CorrectionOptions": "options",
        "read_correction": "corrections",
        "read_corrections": "corrections_parquet",
        "load_correction": "corrections_parquet",
        "corrections_artefact": "corrections_parquet",
        "CorrectionsArtefact": "corrections_parquet",
        "CorrectionSession": "writers",
        "write_correction": "writers",
        "write_recording": "writers",
    },
)
