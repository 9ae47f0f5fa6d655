"""Digital elevation models: GeoTIFF and SRTM ``.hgt`` (plain or zipped) read with rasterio, in any CRS
pyproj knows, sampled at latitude and longitude.

Heights are taken as they are stored, as metres above mean sea level: SRTM's are above the EGM96 geoid,
the datum of PX4's AMSL altitudes (GLOBAL_POSITION_INT.alt), so they compare with what a vehicle
reports without a correction. A file whose CRS names another vertical datum is read, and its datum is
stated in the plan's files (:attr:`Dem.datum`).

Voids (nodata, NaN) are filled from their neighbours when a void is at most ``max_void_px`` pixels;
a larger void inside the area asked for is refused, naming where it is.
"""

from __future__ import annotations

from contextlib import contextmanager

import logging
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from gcs.files.errors import FileFormatError

logger = logging.getLogger(__name__)

#: Largest void (pixels, 8-connected) filled from its neighbours by default: 5 x 5 posts.
MAX_VOID_PX = 25
#: Heights outside this range (metres) are not ground on Earth: a broken or mis-scaled file.
PLAUSIBLE_M = (-500.0, 9000.0)


@dataclass(frozen=True)
class Dem:
    """Ground heights of a DEM window.

    Attributes:
        source: the file it was read from.
        heights_m: float array shape ``(rows, cols)`` in raster order (row 0 at the top of the
            raster, usually north), metres; voids already filled.
        transform: rasterio's affine of the window, pixel ``(col, row)`` corner -> CRS ``(x, y)``.
        crs_wkt: the horizontal CRS of the file, as WKT.
        datum: what the heights are measured from, in words.
        filled_px: how many void pixels were filled from their neighbours.
    """

    source: str
    heights_m: np.ndarray
    transform: object
    crs_wkt: str
    datum: str
    filled_px: int = 0

    def sample_amsl_m(self, lat_deg, lon_deg) -> np.ndarray:
        """Ground heights (bilinear between posts) at WGS84 points, arrays of any one shape; NaN outside
        the window."""
        from pyproj import CRS, Transformer

        tr = Transformer.from_crs(CRS.from_epsg(4326), CRS.from_wkt(self.crs_wkt), always_xy=True)
        x, y = tr.transform(np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float))
        col, row = ~self.transform @ (np.asarray(x), np.asarray(y))
        # pixel centres sit at half-integers of (col, row)
        coords = np.stack([np.asarray(row) - 0.5, np.asarray(col) - 0.5])
        rows, cols = self.heights_m.shape
        out = ndimage.map_coordinates(self.heights_m, coords.reshape(2, -1), order=1, mode="nearest")
        outside = (coords[0] < -0.5) | (coords[0] > rows - 0.5) | (coords[1] < -0.5) | (coords[1] > cols - 0.5)
        return np.where(outside.reshape(-1), np.nan, out).reshape(coords.shape[1:])


def _open_target(path: Path) -> str:
    """What rasterio opens for ``path``: a zipped ``.hgt`` is read inside its archive."""
    if path.suffix.lower() != ".zip":
        return str(path)
    try:
        with zipfile.ZipFile(path) as z:
            names = [n for n in z.namelist() if n.lower().endswith((".hgt", ".tif", ".tiff"))]
    except (zipfile.BadZipFile, OSError) as e:
        raise FileFormatError(f"{path}: not a readable zip archive ({e})") from None
    if len(names) != 1:
        raise FileFormatError(f"{path}: expected one .hgt or .tif inside the archive, found {len(names)}")
    return f"zip://{path.resolve()}!{names[0]}"


def _datum(crs) -> str:
    from pyproj import CRS

    c = CRS.from_wkt(crs.to_wkt())
    for sub in c.sub_crs_list or []:
        if sub.is_vertical:
            return f"{sub.name} (from the file's CRS)"
    return "EGM96 geoid (SRTM; PX4's AMSL), as stored: the file names no vertical datum"


def _window(src, bounds_lonlat, partial: bool = False) -> object:
    """The raster window holding a WGS84 box (west, south, east, north), one post of margin; ``partial``:
    as much of it as the file holds."""
    from pyproj import CRS, Transformer
    from rasterio.windows import Window, from_bounds

    tr = Transformer.from_crs(CRS.from_epsg(4326), CRS.from_wkt(src.crs.to_wkt()), always_xy=True)
    w, s, e, n = tr.transform_bounds(*bounds_lonlat, densify_pts=21)
    if not all(math.isfinite(v) for v in (w, s, e, n)):
        raise FileFormatError(f"{src.name}: the area cannot be expressed in the file's CRS ({src.crs})")
    win = from_bounds(w, s, e, n, transform=src.transform)
    col0, row0 = math.floor(win.col_off) - 1, math.floor(win.row_off) - 1
    col1, row1 = math.ceil(win.col_off + win.width) + 1, math.ceil(win.row_off + win.height) + 1
    left, bottom, right, top = src.bounds
    outside = col0 < -1 or row0 < -1 or col1 > src.width + 1 or row1 > src.height + 1
    if partial:
        outside = col1 <= 0 or row1 <= 0 or col0 >= src.width or row0 >= src.height
    if outside:
        raise FileFormatError(
            f"{src.name}: the area {bounds_lonlat[1]:.5f}..{bounds_lonlat[3]:.5f} N, {bounds_lonlat[0]:.5f}.."
            f"{bounds_lonlat[2]:.5f} E is not covered by the DEM ({left:.5f}..{right:.5f} x, {bottom:.5f}..{top:.5f} y "
            f"in {src.crs})")
    col0, row0 = max(col0, 0), max(row0, 0)
    return Window(col0, row0, min(col1, src.width) - col0, min(row1, src.height) - row0)


def _fill_voids(h: np.ndarray, void: np.ndarray, max_void_px: int, where) -> int:
    """Fill void pixels of ``h`` in place from their nearest valid neighbours; refuse a void larger than
    ``max_void_px`` naming its centre (``where(row, col) -> text``)."""
    if not void.any():
        return 0
    if void.all():
        raise FileFormatError("holds no heights in the area: every post is nodata")
    labels, n = ndimage.label(void, structure=np.ones((3, 3)))
    sizes = np.bincount(labels.ravel())[1:]
    big = int(np.argmax(sizes))
    if sizes[big] > max_void_px:
        r, c = (int(round(v)) for v in ndimage.center_of_mass(labels == big + 1))
        raise FileFormatError(f"a void of {int(sizes[big])} posts (nodata) near {where(r, c)} is larger than the "
                              f"{max_void_px} filled from their neighbours (--max-void-px)")
    _, (ri, ci) = ndimage.distance_transform_edt(void, return_indices=True)
    h[void] = h[ri[void], ci[void]]
    return int(void.sum())


def read_dem(path: Path | str, bounds_lonlat: tuple[float, float, float, float],
             max_void_px: int = MAX_VOID_PX, partial: bool = False) -> Dem:
    """The DEM window of ``path`` covering the WGS84 box ``(west, south, east, north)`` (degrees), voids
    filled (``partial``: as much of the box as the file covers). Any problem is one
    :class:`FileFormatError` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{path}: no such DEM file")
    with _opened(path) as src:
        try:
            win = _window(src, bounds_lonlat, partial)
        except FileFormatError as e:
            raise FileFormatError(str(e).replace(src.name, str(path), 1)) from None
        band = src.read(1, window=win, masked=True)
        transform = src.window_transform(win)
        crs, nodata = src.crs, src.nodata
    h = np.ma.filled(band.astype(float), np.nan)
    if nodata is not None and not math.isnan(nodata):
        h[h == nodata] = np.nan
    lo, hi = PLAUSIBLE_M
    h[(h < lo) | (h > hi)] = np.nan  # SRTM voids are -32768 even where the file states no nodata
    datum = _datum(crs)

    def where(r: int, c: int) -> str:
        from pyproj import CRS, Transformer

        x, y = transform @ (c + 0.5, r + 0.5)
        lon, lat = Transformer.from_crs(CRS.from_wkt(crs.to_wkt()), CRS.from_epsg(4326), always_xy=True).transform(x, y)
        return f"{lat:.5f} N, {lon:.5f} E"

    try:
        filled = _fill_voids(h, np.isnan(h), max_void_px, where)
    except FileFormatError as e:
        raise FileFormatError(f"{path}: {e}") from None
    if filled:
        logger.info("%s: filled %d void posts from their neighbours", path, filled)
    h.setflags(write=False)
    return Dem(str(path), h, transform, crs.to_wkt(), datum, filled)


def check_dem(path: Path | str) -> None:
    """``path`` opens as a raster with a coordinate reference system (its heights are read, for an area,
    only when a plan needs them): FileFormatError naming the file otherwise."""
    with _opened(Path(path)):
        pass


@contextmanager
def _opened(path: Path):
    """The raster at ``path`` opened, with a coordinate reference system; whatever goes wrong opening or
    reading it inside the block is one FileFormatError naming the file."""
    import rasterio
    from rasterio.errors import RasterioError

    try:
        with rasterio.open(_open_target(path)) as src:
            if src.crs is None:
                raise FileFormatError(f"{path}: the DEM has no coordinate reference system")
            yield src
    except FileFormatError:
        raise
    except (RasterioError, OSError, ValueError) as e:
        raise FileFormatError(f"{path}: cannot read as a DEM ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None


def flat_dem(bounds_lonlat: tuple[float, float, float, float], alt_amsl_m: float, source: str) -> Dem:
    """Flat ground at ``alt_amsl_m`` over the WGS84 box ``(west, south, east, north)``: the ground a PX4
    SITL vehicle has (flat at its home's altitude), as a DEM, so that a plan over it is a plan over a map."""
    from pyproj import CRS
    from rasterio.transform import from_bounds

    if not PLAUSIBLE_M[0] <= alt_amsl_m <= PLAUSIBLE_M[1]:
        raise FileFormatError(f"{source}: {alt_amsl_m:.1f} m AMSL is no ground on Earth")
    west, south, east, north = bounds_lonlat
    h = np.full((2, 2), float(alt_amsl_m))
    h.setflags(write=False)
    return Dem(source, h, from_bounds(west, south, east, north, 2, 2), CRS.from_epsg(4326).to_wkt(),
               "flat, at the home's altitude")


def terrain_of(dem: Dem, beyond_m: float):
    """``(lat_deg, lon_deg) -> ground AMSL m`` of the DEM (for a simulator's world, which asks every tick for
    every vehicle); ``beyond_m`` outside the window read. :meth:`Dem.sample_amsl_m`'s bilinear ground, in
    plain floats with its own transformer (one call took 0.5 ms: a transformer built each time)."""
    from pyproj import CRS, Transformer

    tr = Transformer.from_crs(CRS.from_epsg(4326), CRS.from_wkt(dem.crs_wkt), always_xy=True)
    inverse = ~dem.transform
    h = dem.heights_m.tolist()
    rows, cols = dem.heights_m.shape

    def post(r: int, c: int) -> float:  # mode "nearest": the edge beyond the edge
        return h[min(max(r, 0), rows - 1)][min(max(c, 0), cols - 1)]

    def ground(lat_deg: float, lon_deg: float) -> float:
        x, y = tr.transform(lon_deg, lat_deg)
        col, row = inverse @ (x, y)
        r, c = row - 0.5, col - 0.5  # pixel centres sit at half-integers of (col, row)
        if not (-0.5 <= r <= rows - 0.5 and -0.5 <= c <= cols - 0.5):  # off the window (or NaN)
            return beyond_m
        r0, c0 = math.floor(r), math.floor(c)
        fr, fc = r - r0, c - c0
        return ((1 - fr) * ((1 - fc) * post(r0, c0) + fc * post(r0, c0 + 1))
                + fr * ((1 - fc) * post(r0 + 1, c0) + fc * post(r0 + 1, c0 + 1)))

    return ground
