"""The paper's 2-D projection maps: the plane of a ground truth's figure, the test states binned on it, the scene's
landmarks; shared by the feature and the reward report."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.evaluate.pages.figures import CMAP, EMPTY
from ferlctl.evaluate.scoring import projection

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.image import AxesImage

    from ferlctl.evaluate.scoring import Projection
    from ferlctl.kinematics.states import States

GRID = 36  # cells per axis of the projection maps
MARGIN = 0.08  # around the test states' reach and the scene objects, in the plane's units

Extent = tuple[float, float, float, float]


def scene_objects(testset: States) -> dict[str, np.ndarray]:
    """xyz of every scene object, as recorded in the test set (constant over its rows)."""
    return {o: np.array([testset.column(f"{o}.{a}")[0] for a in "xyz"]) for o in testset.layout.objects}


def map_extent(points: np.ndarray, plane: Projection, objects: dict[str, np.ndarray]) -> Extent:
    """(x0, x1, y0, y1) covering every test state and, on a position plane, every scene object, with a margin."""
    if plane.position_axes and objects:
        marks = np.array([[xyz["xyz".index(a)] for a in plane.position_axes] for xyz in objects.values()])
        points = np.vstack([points, marks])
    lo, hi = points.min(axis=0) - MARGIN, points.max(axis=0) + MARGIN
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _grid_mean(points: np.ndarray, values: np.ndarray, extent: Extent) -> np.ndarray:
    """Mean value per cell of a GRID x GRID binning (NaN where no test state falls)."""
    x0, x1, y0, y1 = extent
    ix = np.clip(((points[:, 0] - x0) / (x1 - x0) * GRID).astype(int), 0, GRID - 1)
    iy = np.clip(((points[:, 1] - y0) / (y1 - y0) * GRID).astype(int), 0, GRID - 1)
    sums = np.zeros((GRID, GRID))
    counts = np.zeros((GRID, GRID))
    np.add.at(sums, (iy, ix), values)
    np.add.at(counts, (iy, ix), 1)
    with np.errstate(invalid="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def _label(ax: Axes, text: str, xy: tuple[float, float], offset: tuple[int, int] = (6, 6)) -> None:
    """A landmark's name, white on a dark box so it reads on any colour of the map."""
    ax.annotate(
        text,
        xy,
        xytext=offset,
        textcoords="offset points",
        va="bottom" if offset[1] > 0 else "top",
        color="white",
        fontsize=10,
        fontweight="bold",
        bbox={"boxstyle": "round,pad=0.15", "facecolor": "black", "alpha": 0.55, "linewidth": 0},
    )


@dataclass
class MapScene:
    """What every projection panel shares: the plane, the test states on it, its extent and the landmarks."""

    plane: Projection
    points: np.ndarray
    extent: Extent
    objects: dict[str, np.ndarray]

    @classmethod
    def of(cls, gt: str, testset: States) -> MapScene:
        """The plane of the paper's figure for ``gt``, sized to the test states and the scene."""
        plane = projection(gt, testset.layout)
        points = testset.x[:, plane.columns]
        objects = scene_objects(testset)
        return cls(plane, points, map_extent(points, plane, objects), objects)

    def draw(self, ax: Axes, values: np.ndarray, *, labels: bool = True) -> AxesImage:
        """One map: mean value per cell (grey where empty), objects or the upright arrow, the table line."""
        import matplotlib as mpl

        cmap = mpl.colormaps[CMAP].with_extremes(bad=EMPTY)
        image = ax.imshow(
            _grid_mean(self.points, values, self.extent),
            origin="lower",
            extent=self.extent,
            aspect="equal",
            vmin=0,
            vmax=1,
            cmap=cmap,
            interpolation="nearest",
        )
        x0, x1, y0, y1 = self.extent
        axes = self.plane.position_axes
        if axes is None:  # the coffee plane: the paper's arrow for the cup upright
            ax.annotate("", xy=(0, 0.9), xytext=(0, 0), arrowprops={"arrowstyle": "-|>", "color": "white", "lw": 2})
            if labels:
                _label(ax, "cup upright", (0, 0.5))
        else:
            if "z" in axes:
                vertical = axes.index("z") == 1
                (ax.axhline if vertical else ax.axvline)(0, color="white", linestyle="--", linewidth=1)
                if labels:
                    _label(ax, "table (z = 0)", (x0, 0) if vertical else (0, y0), (4, -8))
            for name, xyz in self.objects.items():
                u, v = (xyz["xyz".index(a)] for a in axes)
                ax.plot(u, v, marker="X", markersize=11, color="white", markeredgecolor="crimson", markeredgewidth=1.5)
                if labels:
                    _label(ax, name, (u, v))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        return image


COLOURBAR_LABEL = "feature value, mean per cell (grey: no test state)"


def colourbar(figure: Figure, image: AxesImage, axes: Any) -> None:
    """The one colour scale every map of a figure shares."""
    figure.colorbar(image, ax=axes, shrink=0.9, label=COLOURBAR_LABEL)
