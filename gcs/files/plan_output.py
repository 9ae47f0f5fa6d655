"""Files of a planned path: CSV, JSON, metrics, the grid as ``.npz``; and its figures."""

from __future__ import annotations

import json
from pathlib import Path as FsPath

import numpy as np

from gcs.files.atomic import atomic_path, write_text
from planner.grid import Grid
from planner.metrics import PathMetrics
from planner.path import Path


def write_path_files(out_dir: FsPath, path: Path, metrics: PathMetrics, meta: dict) -> list[FsPath]:
    """Write ``path.csv``, ``path.json``, ``metrics.json`` and ``grid.npz`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    grid = path.grid
    ijk = path.points_ijk
    enu = path.points_enu_m
    csv = out_dir / "path.csv"
    rows = ["i,j,k,x_east_m,y_north_m,z_up_m"] + [
        f"{a:.4f},{b:.4f},{c:.4f},{x:.3f},{y:.3f},{z:.3f}" for (a, b, c), (x, y, z) in zip(ijk, enu)
    ]
    write_text(csv, "\n".join(rows) + "\n")
    js = out_dir / "path.json"
    write_text(js, json.dumps({
        "frame": "local ENU (x east, y north, z up), metres; indices (i, j, k) with integers at cell centres",
        "cell_m": grid.cell_m,
        "origin_enu_m": list(grid.origin_enu_m),
        **meta,
        "points_ijk": np.round(ijk, 4).tolist(),
        "points_enu_m": np.round(enu, 3).tolist(),
    }, indent=1))
    mj = out_dir / "metrics.json"
    write_text(mj, json.dumps(metrics.to_dict(), indent=2))
    npz = out_dir / "grid.npz"
    save_grid(npz, grid)
    return [csv, js, mj, npz]


def save_grid(file: FsPath, grid: Grid) -> None:
    """The grid in one ``.npz``: occupancy (bool nx, ny, nz), surface (int nx, ny), cell_m, origin_enu_m."""
    with atomic_path(file) as tmp_npz:
        np.savez_compressed(tmp_npz, occupancy=grid.occupied, surface=grid.surface,
                            cell_m=np.float64(grid.cell_m), origin_enu_m=np.asarray(grid.origin_enu_m))


def load_grid(file: FsPath) -> Grid:
    """The grid written by :func:`save_grid`."""
    with np.load(file) as z:
        return Grid(z["occupancy"], float(z["cell_m"]), tuple(z["origin_enu_m"].tolist()))
