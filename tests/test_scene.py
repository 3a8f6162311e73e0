"""Scene files: objects, and the per_trace section that moves them between simulated traces."""

from __future__ import annotations

from pathlib import Path

import pytest

from ferlctl.errors import UsageError
from ferlctl.scene import load_scene

BASE = "objects:\n  human: [-0.2, -0.5, 0.6]\n  laptop: [-0.8, 0.0, 0.0]\n"


def _scene(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scene.yaml"
    path.write_text(BASE + text)
    return path


def test_ranges_draw_per_trace_from_the_seed_and_other_axes_stay(tmp_path: Path) -> None:
    scene = load_scene(_scene(tmp_path, "per_trace:\n  laptop:\n    x: [-0.9, -0.5]\n    y: [-0.3, 0.3]\n"))
    placed = scene.trace_objects(50, seed=4)
    assert placed == scene.trace_objects(50, seed=4)
    assert placed != scene.trace_objects(50, seed=5)
    laptops = [p["laptop"] for p in placed]
    assert all(-0.9 <= x <= -0.5 and -0.3 <= y <= 0.3 and z == 0.0 for x, y, z in laptops)
    assert len(set(laptops)) == 50
    assert min(x for x, _, _ in laptops) < -0.85
    assert max(x for x, _, _ in laptops) > -0.55
    assert all(p["human"] == (-0.2, -0.5, 0.6) for p in placed)
    assert list(placed[0]) == ["human", "laptop"]  # the scene's object order (the raw state's)


def test_a_list_is_taken_in_turn_and_no_per_trace_is_the_scene(tmp_path: Path) -> None:
    scene = load_scene(_scene(tmp_path, "per_trace:\n  laptop: [[-0.8, 0, 0], [-0.6, 0.2, 0.1]]\n"))
    assert [p["laptop"] for p in scene.trace_objects(3, seed=0)] == [(-0.8, 0, 0), (-0.6, 0.2, 0.1), (-0.8, 0, 0)]
    fixed = load_scene(_scene(tmp_path, ""))
    assert fixed.trace_objects(2, seed=0) == [fixed.objects, fixed.objects]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("per_trace:\n  cup: {x: [0, 1]}\n", "per_trace names 'cup', which is not among the scene's objects"),
        ("per_trace:\n  laptop: {x: [1, 0]}\n", "per_trace laptop.x needs [low, high] with low <= high"),
        ("per_trace:\n  laptop: {w: [0, 1]}\n", "needs a list of [x, y, z] or ranges like x: [low, high]"),
        ("per_trace:\n  laptop: [[0, 0]]\n", "needs [x, y, z]"),
        ("per_trace: [1]\n", "per_trace must map object names"),
        ("per_traces:\n  laptop: {x: [0, 1]}\n", "unknown scene key(s) per_traces"),
    ],
)
def test_bad_per_trace_sections_name_the_file_and_problem(tmp_path: Path, text: str, message: str) -> None:
    path = _scene(tmp_path, text)
    with pytest.raises(UsageError, match="^" + str(path).replace(".", r"\.")) as error:
        load_scene(path)
    assert message in str(error.value)
