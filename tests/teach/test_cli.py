"""`ferlctl teach` as a user runs it: bad input is one line before the server starts; Ctrl-C ends it cleanly."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np

from ferlctl.kinematics import RobotModel
from ferlctl.scene import load_scene
from ferlctl.teach import TeachSession
from ferlctl.vocabulary import Order
from tests.conftest import as_a_terminal_job, assert_user_error, run_cli
from tests.teach.conftest import LAPTOP, free_port


def test_a_scene_or_urdf_that_does_not_load_is_one_line(tmp_path: Path) -> None:
    broken = tmp_path / "broken.yaml"
    broken.write_text("objects: [1, 2\n")
    assert_user_error(run_cli("teach", "--scene", broken, "-o", tmp_path / "s"), 2, "broken.yaml", "not valid YAML")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text("<robot name='arm'><link name='a'/></robot>")
    assert_user_error(run_cli("teach", "--urdf", urdf, "-o", tmp_path / "s"), 1, "arm.urdf", "no movable joint")
    assert_user_error(run_cli("teach", "--practice", "elbow", "-o", tmp_path / "s"), 2, "elbow")
    assert not (tmp_path / "s").exists()  # nothing was started or written


def test_a_port_in_use_says_so(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = run_cli("teach", "--scene", LAPTOP, "-o", tmp_path / "s", "--port", port)
    assert_user_error(result, 2, f"127.0.0.1:{port} is in use", "--port")
    assert not (tmp_path / "s").exists()


def test_a_folder_of_other_files_or_another_order_is_refused(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    assert_user_error(run_cli("teach", "-o", tmp_path, "--port", free_port()), 2, "not a teaching session folder")
    model, scene = RobotModel.load(), load_scene(LAPTOP)
    TeachSession.open(tmp_path / "s", model, scene.objects, Order.decreasing, None, ["laptop"])
    result = run_cli("teach", "--scene", LAPTOP, "-o", tmp_path / "s", "--order", "increasing", "--port", free_port())
    assert_user_error(result, 2, "taught decreasing")


def test_ctrl_c_ends_it_cleanly_with_the_session_on_disk(tmp_path: Path) -> None:
    model, scene = RobotModel.load(), load_scene(LAPTOP)
    session = TeachSession.open(tmp_path / "s", model, scene.objects, Order.decreasing, str(LAPTOP), ["laptop"])
    trace = np.linspace(np.zeros(7), np.full(7, 0.5), 6)
    session.save("laptop", trace, (9.0, 1.0))  # a trace saved earlier: the rerun continues the session
    command = [sys.executable, "-m", "ferlctl", "teach", "--scene", str(LAPTOP), "-o", str(tmp_path / "s")]
    with subprocess.Popen(
        [*command, "--task", "laptop", "--port", str(free_port())],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=as_a_terminal_job(),  # noqa: PLW1509 - the child only sets dispositions
    ) as proc:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("teaching page: http://127.0.0.1:"), (line, proc.stderr.read() if proc.stderr else "")
        proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=300)
        finally:  # a page that outlives its Ctrl-C fails the test instead of hanging it
            proc.kill()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert "stopped; 1 saved trace(s)" in out
    document = json.loads((tmp_path / "s" / "session.json").read_text())
    np.testing.assert_array_equal(np.array(document["tasks"]["laptop"]["traces"][0]), trace)
    assert document["tasks"]["laptop"]["ratings"] == [[9.0, 1.0]]
    assert (tmp_path / "s" / "laptop.mcap").is_file()
    assert not list((tmp_path / "s").glob("*.tmp"))
