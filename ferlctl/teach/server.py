"""Starting and stopping the teaching page: the port, the viser server, the app and its panel.

The port is tried before viser starts, because viser would silently move to the next free one; the
address is 127.0.0.1 unless the caller opens it deliberately. Viser serves its own client from its
package, so the page needs no network.
"""

from __future__ import annotations

import contextlib
import errno
import io
import socket
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ferlctl.errors import UsageError
from ferlctl.teach.app import TeachApp
from ferlctl.teach.panel import Panel

if TYPE_CHECKING:
    import viser

    from ferlctl.scene import Scene
    from ferlctl.teach.meshes import LinkMesh
    from ferlctl.teach.session import TeachSession
    from ferlctl.teach.tasks import Task

CAMERA_POSITION = (0.9, -2.2, 1.5)
CAMERA_LOOK_AT = (-0.35, 0.0, 0.3)
CAMERA_FOV = 50.0  # degrees, vertical


def check_port(host: str, port: int) -> None:
    """Refuse a port that is taken (or an address this machine does not have) before anything starts."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as err:
            reason = "is in use" if err.errno == errno.EADDRINUSE else f"cannot be opened ({err.strerror})"
            msg = f"{host}:{port} {reason}; choose another `port`"
            raise UsageError(msg, parameter="port", value=port) from None


@dataclass
class Served:
    """A running teaching page."""

    server: viser.ViserServer
    app: TeachApp
    panel: Panel

    @property
    def url(self) -> str:
        """Where the page is."""
        host = self.server.get_host()
        return f"http://{f'[{host}]' if ':' in host else host}:{self.server.get_port()}/"

    def stop(self) -> None:
        """Stop recording and serving (what was saved is on disk already)."""
        self.app.close()
        self.server.stop()


def serve(
    session: TeachSession,
    scene: Scene | None,
    tasks: list[Task],
    *,
    host: str,
    port: int,
    clock: bool = True,
    meshes: list[LinkMesh] | None = None,
) -> Served:
    """Serve the teaching page for ``session``, the robot drawn with ``meshes`` (``load_meshes``) if any;
    ``clock`` off leaves sampling to the caller (scripted use)."""
    import viser

    check_port(host, port)
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints its own banner; the caller prints the URL
        server = viser.ViserServer(host=host, port=port, verbose=False)
    if server.get_port() != port:  # taken between the check and the start
        server.stop()
        raise UsageError(f"{host}:{port} is in use; choose another `port`", parameter="port", value=port)
    server.initial_camera.position = CAMERA_POSITION
    server.initial_camera.look_at = CAMERA_LOOK_AT
    server.initial_camera.up = (0.0, 0.0, 1.0)
    server.initial_camera.fov = float(np.radians(CAMERA_FOV))
    app = TeachApp(server, session, scene, tasks, meshes)
    panel = Panel(server, app)
    if clock:
        app.start_clock()
    return Served(server, app, panel)
