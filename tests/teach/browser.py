"""Driving the teaching page in Debian's headless chromium through playwright (never its own browser)."""

from __future__ import annotations

import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from ferlctl.teach import server as teach_server

WIDTH, HEIGHT = 1400, 1000
FLAGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"]


@dataclass
class Page:
    """A browser tab on the page, with everything it logged and fetched."""

    tab: Any
    errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)

    def text(self, fragment: str) -> str:
        """The text of the first element holding ``fragment``."""
        locator = self.tab.get_by_text(fragment).first
        locator.wait_for()
        return str(locator.inner_text())

    def wait_change(self, fragment: str, before: str, timeout: float = 300.0) -> str:
        """Poll the element holding ``fragment`` until its text differs from ``before``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            now = self.text(fragment)
            if now != before:
                return now
        msg = f"{fragment!r} stayed {before!r}"
        raise AssertionError(msg)

    def click(self, label: str) -> None:
        """Press a button by its label."""
        self.tab.get_by_role("button", name=label, exact=True).click()


def pixel(point: np.ndarray) -> np.ndarray:
    """Where a world point appears in the page, for the camera the server sets (three.js's projection)."""
    eye = np.asarray(teach_server.CAMERA_POSITION)
    forward = np.asarray(teach_server.CAMERA_LOOK_AT) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = np.asarray(point) - eye
    half = np.tan(np.radians(teach_server.CAMERA_FOV) / 2) * float(d @ forward)
    x, y = float(d @ right) / (half * WIDTH / HEIGHT), float(d @ up) / half
    return np.array([(x + 1) / 2 * WIDTH, (1 - y) / 2 * HEIGHT])


@contextmanager
def browse(url: str) -> Iterator[Page]:
    """A headless chromium tab on ``url``; the test is skipped where chromium or playwright is missing."""
    executable = shutil.which("chromium")
    if executable is None:
        pytest.skip("Debian's chromium is not installed (scripts/ensure-browser.sh)")
    sync = pytest.importorskip("playwright.sync_api")
    with sync.sync_playwright() as driver:
        browser = driver.chromium.launch(executable_path=executable, args=FLAGS)
        try:
            tab = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
            tab.set_default_timeout(120_000)  # a loaded machine renders the software WebGL slowly
            page = Page(tab)
            tab.on("console", lambda m: page.errors.append(m.text) if m.type == "error" else None)
            tab.on("pageerror", lambda e: page.errors.append(str(e)))
            tab.on("request", lambda r: page.requests.append(r.url))
            tab.goto(url)
            page.text("Traces saved:")
            yield page
        finally:
            browser.close()


def drag(page: Page, centre: np.ndarray, axis: np.ndarray, reach: float, steps: int) -> list[str]:
    """Drag the handle along ``axis`` by its arrow (the gizmo's arrows point along +x, +y, +z; grabbed ``reach``
    metres out) ``steps`` times by 12 px, waiting for the arm to follow each time; returns every joint
    readout the page showed."""
    grab = pixel(centre + reach * np.abs(axis))
    direction = pixel(centre + axis) - pixel(centre)
    direction /= np.linalg.norm(direction)
    seen = [page.text("q = ")]
    page.tab.mouse.move(*grab)
    page.tab.mouse.down()
    for k in range(1, steps + 1):
        page.tab.mouse.move(*(grab + 12.0 * k * direction))
        seen.append(page.wait_change("q = ", seen[-1]))
    page.tab.mouse.up()
    return seen


def readout(text: str) -> np.ndarray:
    """Joint angles from the page's readout line."""
    return np.array([float(v) for v in text.split("=", 1)[1].split(",")])
