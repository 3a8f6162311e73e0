"""Regenerate examples/teaching_session.bag: a small synthetic Kinova JACO2 teaching session.

Three feature traces as the Kinova ROS driver would record them (kinova_msgs/JointAngles in
degrees on /j2s7s300_driver/out/joint_angles, 10 Hz) with trace_start/trace_end annotations and
stationary holds before and after every trace. Deterministic: ``python examples/make_example.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ferlctl.recordings.writers import Session, write_ros1

HOME = np.array([3.14, 2.9, 0.0, 0.75, 0.0, 4.4, 0.0])  # a typical JACO2 pose above the table


def main() -> None:
    """Write the example recording next to this script."""
    rng = np.random.default_rng(2021)
    traces = []
    for _ in range(3):
        start = HOME + rng.uniform(-0.6, 0.6, 7)
        goal = start + rng.uniform(-0.8, 0.8, 7)
        s = np.linspace(0.0, 1.0, int(rng.integers(20, 30)))[:, None]
        traces.append(start + (goal - start) * (3 * s**2 - 2 * s**3) + rng.normal(0, 0.002, (len(s), 7)))
    names = [f"j2s7s300_joint_{i}" for i in range(1, 8)]
    target = Path(__file__).with_name("teaching_session.bag")
    target.unlink(missing_ok=True)
    write_ros1(target, Session(traces, names, hold=5), topic="/j2s7s300_driver/out/joint_angles", joint_angles=True)


if __name__ == "__main__":
    main()
