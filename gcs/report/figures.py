"""Matplotlib figures written to PNG files (the Agg backend: no screen needed)."""

from __future__ import annotations

from pathlib import Path as FsPath

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gcs.files.atomic import atomic_path  # noqa: E402
from planner.route_geometry import horizontal_arc_length  # noqa: E402
from planner.grid import Grid  # noqa: E402


def save_png(fig, path: FsPath, dpi: int = 100) -> FsPath:
    """Write ``fig`` to ``path`` as PNG, whole or not at all (:mod:`gcs.files.atomic`)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    return FsPath(path)


def _terrain_axes_3d(ax, grid: Grid, stride: int) -> None:
    nx, ny, _ = grid.shape
    x = grid.origin_enu_m[0] + (np.arange(0, nx, stride) + 0.5) * grid.cell_m
    y = grid.origin_enu_m[1] + (np.arange(0, ny, stride) + 0.5) * grid.cell_m
    X, Y = np.meshgrid(x, y, indexing="ij")
    Z = grid.origin_enu_m[2] + (grid.surface[::stride, ::stride] + 1) * grid.cell_m
    ax.plot_surface(X, Y, Z, cmap="terrain", linewidth=0, antialiased=False, alpha=0.75, rstride=1, cstride=1)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("up (m)")
    ax.set_zlim(grid.origin_enu_m[2], grid.origin_enu_m[2] + grid.shape[2] * grid.cell_m)


def plot_paths_3d(file: FsPath, grid: Grid, tracks: dict[str, np.ndarray], title: str) -> None:
    """3-D view and top view of ENU tracks (each float ``(N, 3)`` metres) over the terrain."""
    fig = plt.figure(figsize=(15, 6.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.computed_zorder = False  # tracks drawn after the terrain stay in front of it
    _terrain_axes_3d(ax, grid, max(1, grid.shape[0] // 60))
    for name, pts in tracks.items():
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], lw=2.5, label=name, zorder=10)
        ax.scatter(*pts[0], marker="o", s=30, zorder=11)
        ax.scatter(*pts[-1], marker="*", s=80, zorder=11)
    ax.view_init(elev=40, azim=-75)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title)
    top = fig.add_subplot(1, 2, 2)
    plot_top_view(top, grid, tracks)
    fig.tight_layout()
    save_png(fig, file, 110)
    plt.close(fig)


def plot_top_view(ax, grid: Grid, tracks: dict[str, np.ndarray], background: np.ndarray | None = None,
                  cmap: str = "terrain") -> None:
    """Top view: ``background`` (float ``(nx, ny)``, default the ground height) with the tracks over it."""
    nx, ny, _ = grid.shape
    ox, oy = grid.origin_enu_m[0], grid.origin_enu_m[1]
    img = (grid.surface + 1) * grid.cell_m + grid.origin_enu_m[2] if background is None else background
    extent = (ox, ox + nx * grid.cell_m, oy, oy + ny * grid.cell_m)
    im = ax.imshow(img.T, origin="lower", extent=extent, cmap=cmap, aspect="equal")
    plt.colorbar(im, ax=ax, shrink=0.8, label="ground (m)" if background is None else "")
    for name, pts in tracks.items():
        ax.plot(pts[:, 0], pts[:, 1], lw=2, label=name)
        ax.plot(pts[0, 0], pts[0, 1], "o", color="k", ms=4)
        ax.plot(pts[-1, 0], pts[-1, 1], "*", color="k", ms=8)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("top view")


def draw_ground_and_level(ax, x: np.ndarray, ground_m: np.ndarray, grid: Grid, level_cells: int | None = None,
                          band_cells: int = 1) -> None:
    """The terrain under a track (``ground_m`` against ``x``) and, with a flight level, its band
    (layer ``Surface + L`` +- ``band_cells``) on an altitude plot."""
    ax.fill_between(x, grid.origin_enu_m[2], ground_m, color="tab:brown", alpha=0.5, label="terrain under it")
    if level_cells is not None:
        lvl = ground_m + (level_cells - 0.5) * grid.cell_m  # centre of layer Surface + L
        ax.fill_between(x, lvl - band_cells * grid.cell_m, lvl + band_cells * grid.cell_m, color="tab:green",
                        alpha=0.25, label=f"flight level {level_cells} cells +-{band_cells}")
        ax.plot(x, lvl, color="tab:green", lw=1, ls="--")


def plot_profile(file: FsPath, grid: Grid, tracks: dict[str, np.ndarray], title: str,
                 level_cells: int | None = None, band_cells: int = 1,
                 references: list[np.ndarray] | None = None) -> None:
    """Altitude of each ENU track against the terrain under it along the track, with the level band;
    ``references[k]`` (ENU) is drawn dashed as track ``k``'s ideal path.

    One panel per track (the paper's Figures 9 and 11).
    """
    n = len(tracks)
    fig, axes = plt.subplots(n, 1, figsize=(10, 3.2 * n), squeeze=False)
    for k, (ax, (name, pts)) in enumerate(zip(axes[:, 0], tracks.items())):
        s = horizontal_arc_length(pts)
        draw_ground_and_level(ax, s, grid.ground_top_m(grid.enu_to_index(pts)), grid, level_cells, band_cells)
        if references is not None:
            ref = references[k]
            ax.plot(horizontal_arc_length(ref), ref[:, 2], "--", color="k", lw=1.2, label="ideal path")
        ax.plot(s, pts[:, 2], color="tab:blue", lw=2, label=name)
        ax.set_xlabel("along track (m)")
        ax.set_ylabel("altitude (m)")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].set_title(title)
    fig.tight_layout()
    save_png(fig, file, 110)
    plt.close(fig)
