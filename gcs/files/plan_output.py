"""Files of a planned path: CSV, JSON, metrics, the grid as ``.npz``; and its figures."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path as FsPath

import numpy as np

from gcs.files.atomic import atomic_path, write_text
from planner.grid import Grid
from planner.metrics import PathMetrics
from planner.path import Path


def write_path_files(out_dir: FsPath, path: Path, metrics: PathMetrics, meta: dict,
                     lla: np.ndarray | None = None) -> list[FsPath]:
    """Write ``path.csv``, ``path.json``, ``metrics.json`` and ``grid.npz`` into ``out_dir``; with ``lla``
    (float ``(N, 3)``: lat_deg, lon_deg, alt_amsl_m of each point) the WGS84 columns too."""
    out_dir.mkdir(parents=True, exist_ok=True)
    grid = path.grid
    ijk = path.points_ijk
    enu = path.points_enu_m
    csv = out_dir / "path.csv"
    head = "i,j,k,x_east_m,y_north_m,z_up_m" + (",lat_deg,lon_deg,alt_amsl_m" if lla is not None else "")
    rows = [head] + [
        f"{a:.4f},{b:.4f},{c:.4f},{x:.3f},{y:.3f},{z:.3f}" for (a, b, c), (x, y, z) in zip(ijk, enu)
    ]
    if lla is not None:
        rows[1:] = [f"{r},{la:.8f},{lo:.8f},{al:.2f}" for r, (la, lo, al) in zip(rows[1:], lla)]
    write_text(csv, "\n".join(rows) + "\n")
    js = out_dir / "path.json"
    write_text(js, json.dumps({
        "frame": "local ENU (x east, y north, z up), metres; indices (i, j, k) with integers at cell centres",
        "cell_m": grid.cell_m,
        "origin_enu_m": list(grid.origin_enu_m),
        **meta,
        "points_ijk": np.round(ijk, 4).tolist(),
        "points_enu_m": np.round(enu, 3).tolist(),
        **({"points_wgs84_amsl": np.round(lla, 8).tolist()} if lla is not None else {}),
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
    """The grid written by :func:`save_grid`; ValueError naming what is wrong when the file is not one
    (not a zip, truncated, a key missing or of the wrong kind), PlanningError when its grid is invalid."""
    try:
        z = np.load(file, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("not a grid.npz (one array, not an archive of arrays)")
        with z:
            missing = {"occupancy", "cell_m", "origin_enu_m"} - set(z.files)
            if missing:
                raise ValueError(f"not a grid.npz of fm2gcs plan: no {', '.join(sorted(missing))}")
            cell_m, origin = z["cell_m"], z["origin_enu_m"]
            if cell_m.shape != () or cell_m.dtype.kind != "f" or origin.shape != (3,) or origin.dtype.kind != "f":
                raise ValueError("cell_m must be one number and origin_enu_m three")
            return Grid(z["occupancy"], float(cell_m), tuple(origin.tolist()))
    except zipfile.BadZipFile as e:
        raise ValueError(f"not a grid.npz (a damaged or truncated archive: {e})") from None


def path_of_points(grid: Grid, points_ijk: np.ndarray) -> Path:
    """A :class:`planner.path.Path` of index-space points ``(N, 3)`` over ``grid``."""
    return Path(np.asarray(points_ijk, dtype=float), grid)
