"""DEMs: the real Zurich GeoTIFF and SRTM .hgt tile, another CRS, voids, bad files; the grid built from
them and the geographic points placed on it (checked against rasterio's own reading)."""

from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import rowcol

from gcs.files.errors import FileFormatError
from gcs.maps.area import AreaSpec, area_from_dem, bounds_lonlat
from gcs.maps.dem import read_dem

DATA = Path(__file__).resolve().parents[2] / "data"
ZURICH = DATA / "zurich_srtm_1arcsec.tif"
HGT_ZIP = DATA / "rasterio_N10W110.hgt.zip"
SITL_HOME = (47.397742, 8.545594)
SPEC = AreaSpec(cell_m=10.0, headroom_m=100.0, centre=SITL_HOME, size_m=(1000.0, 800.0))


def _raw_post(path, lat, lon) -> float:
    with rasterio.open(path) as src:
        r, c = rowcol(src.transform, lon, lat)
        return float(src.read(1)[r, c])


def test_zurich_geotiff_heights_at_a_post_are_the_files_own():
    dem = read_dem(ZURICH, bounds_lonlat(SPEC))
    with rasterio.open(ZURICH) as src:
        # the centre of a post: bilinear sampling there is the post itself
        lon, lat = src.xy(40, 120)
        want = float(src.read(1)[40, 120])
    assert dem.sample_amsl_m(np.array(lat), np.array(lon)) == pytest.approx(want, abs=1e-3)
    assert "EGM96" in dem.datum
    assert dem.filled_px == 0


def test_grid_around_the_sitl_home_holds_the_ground_and_the_headroom():
    area = area_from_dem(read_dem(ZURICH, bounds_lonlat(SPEC)), SPEC)
    nx, ny, nz = area.grid.shape
    assert (nx, ny) == (100, 80)
    top_m = area.grid.origin_enu_m[2] + nz * area.grid.cell_m
    assert top_m >= area.ground_amsl_m.max() + SPEC.headroom_m - 1.0
    assert (area.grid.surface >= 0).all()  # the floor is under the ground everywhere
    # the ground under the home is the file's (PX4 SITL's home is at 488 m AMSL on this DEM's ground)
    ij = area.column_of(*SITL_HOME)
    assert area.ground_amsl_m[ij] == pytest.approx(_raw_post(ZURICH, *SITL_HOME), abs=6.0)
    assert 480 < area.ground_amsl_m[ij] < 495


def test_a_geographic_point_round_trips_through_its_cell():
    area = area_from_dem(read_dem(ZURICH, bounds_lonlat(SPEC)), SPEC)
    lat, lon, agl = 47.3990, 8.5420, 40.0
    ijk = area.ijk_of(lat, lon, agl)
    back = area.to_geodetic(np.array(ijk, dtype=float))
    cell = area.grid.cell_m
    assert abs(back[0] - lat) * 111_132 < cell
    assert abs(back[1] - lon) * 75_000 < cell
    ground = area.ground_amsl_m[ijk[0], ijk[1]]
    assert back[2] - ground == pytest.approx(agl, abs=cell)


def test_a_zipped_srtm_hgt_tile_reads():
    spec = AreaSpec(cell_m=90.0, headroom_m=100.0, centre=(10.30, -109.22), size_m=(3000.0, 3000.0))
    dem = read_dem(HGT_ZIP, bounds_lonlat(spec))
    area = area_from_dem(dem, spec)
    assert area.grid.shape[:2] == (34, 34)
    assert np.isfinite(area.ground_amsl_m).all()
    assert "EGM96" in dem.datum


def test_a_plain_hgt_reads_as_its_zip(tmp_path):
    import zipfile

    with zipfile.ZipFile(HGT_ZIP) as z:
        z.extract("N10W110.hgt", tmp_path)
    spec = AreaSpec(cell_m=90.0, headroom_m=100.0, centre=(10.30, -109.22), size_m=(3000.0, 3000.0))
    plain = area_from_dem(read_dem(tmp_path / "N10W110.hgt", bounds_lonlat(spec)), spec)
    zipped = area_from_dem(read_dem(HGT_ZIP, bounds_lonlat(spec)), spec)
    assert np.array_equal(plain.ground_amsl_m, zipped.ground_amsl_m)


def test_the_simulators_ground_is_the_dems_bilinear_ground_and_beyond_it_the_homes():
    """``terrain_of`` (the simulator's world, asked every tick) in plain floats: the same ground as
    ``sample_amsl_m`` within a nanometre over the window and at its edges, ``beyond_m`` off it."""
    from gcs.maps.dem import terrain_of

    dem = read_dem(ZURICH, bounds_lonlat(SPEC))
    ground = terrain_of(dem, beyond_m=-1.0)
    rng = np.random.default_rng(5)
    lat = rng.uniform(SITL_HOME[0] - 0.006, SITL_HOME[0] + 0.006, 400)
    lon = rng.uniform(SITL_HOME[1] - 0.009, SITL_HOME[1] + 0.009, 400)
    want = dem.sample_amsl_m(lat, lon)
    got = np.array([ground(a, b) for a, b in zip(lat, lon)])
    inside = np.isfinite(want)
    assert inside.sum() > 100 and (~inside).sum() > 10  # both the window and beyond it
    assert np.abs(got[inside] - want[inside]).max() < 1e-9
    assert np.all(got[~inside] == -1.0)


def test_another_crs_gives_the_same_ground(tmp_path):
    """The Zurich DEM warped into Swiss LV95 (EPSG:2056) by rasterio: the same ground within a few metres."""
    from rasterio.warp import Resampling, calculate_default_transform, reproject

    out = tmp_path / "lv95.tif"
    with rasterio.open(ZURICH) as src:
        tr, w, h = calculate_default_transform(src.crs, "EPSG:2056", src.width, src.height, *src.bounds)
        meta = {**src.meta, "crs": "EPSG:2056", "transform": tr, "width": w, "height": h}
        with rasterio.open(out, "w", **meta) as dst:
            reproject(rasterio.band(src, 1), rasterio.band(dst, 1), dst_nodata=src.nodata, resampling=Resampling.bilinear)
    a = area_from_dem(read_dem(ZURICH, bounds_lonlat(SPEC)), SPEC)
    b = area_from_dem(read_dem(out, bounds_lonlat(SPEC)), SPEC)
    assert np.abs(a.ground_amsl_m - b.ground_amsl_m).max() < 5.0
    assert np.abs(a.ground_amsl_m - b.ground_amsl_m).mean() < 1.0


def _with_hole(tmp_path, rows: slice, cols: slice, name="hole.tif"):
    out = tmp_path / name
    with rasterio.open(ZURICH) as src:
        data = src.read(1)
        data[rows, cols] = src.nodata
        with rasterio.open(out, "w", **src.meta) as dst:
            dst.write(data, 1)
    return out


def test_a_small_void_is_filled_from_its_neighbours(tmp_path):
    f = _with_hole(tmp_path, slice(52, 55), slice(98, 101))
    dem = read_dem(f, bounds_lonlat(SPEC))
    assert dem.filled_px == 9
    ref = read_dem(ZURICH, bounds_lonlat(SPEC))
    assert np.isfinite(dem.heights_m).all()
    assert np.abs(dem.heights_m - ref.heights_m).max() < 20.0


def test_a_large_void_is_refused_naming_where(tmp_path):
    f = _with_hole(tmp_path, slice(48, 58), slice(95, 105))  # 10 x 10 posts about the home
    with pytest.raises(FileFormatError, match=r"hole.tif: a void of 100 posts \(nodata\) near 47\.39[78]\d+ N, 8\.54[56]\d+ E"):
        read_dem(f, bounds_lonlat(SPEC))
    assert read_dem(f, bounds_lonlat(SPEC), max_void_px=100).filled_px == 100


@pytest.mark.parametrize("mutate, message", [
    (lambda p: p.write_bytes(ZURICH.read_bytes()[:4000]), "cannot read as a DEM"),
    (lambda p: p.write_bytes(b"II*\x00" + bytes(range(256)) * 8), "cannot read as a DEM"),
    (lambda p: p.write_text("hello"), "cannot read as a DEM"),
])
def test_corrupt_and_truncated_files_are_one_error_naming_the_file(tmp_path, mutate, message):
    f = tmp_path / "bad.tif"
    mutate(f)
    with pytest.raises(FileFormatError, match=f"bad.tif: {message}"):
        read_dem(f, bounds_lonlat(SPEC))


def test_nodata_everywhere_and_uncovered_areas_are_refused(tmp_path):
    f = _with_hole(tmp_path, slice(None), slice(None), "empty.tif")
    with pytest.raises(FileFormatError, match="empty.tif: holds no heights in the area"):
        read_dem(f, bounds_lonlat(SPEC))
    far = AreaSpec(cell_m=10.0, headroom_m=100.0, centre=(46.0, 7.0), size_m=(500.0, 500.0))
    with pytest.raises(FileFormatError, match="zurich_srtm_1arcsec.tif: the area .* is not covered by the DEM"):
        read_dem(ZURICH, bounds_lonlat(far))


def test_a_file_without_or_with_the_wrong_crs_is_refused(tmp_path):
    with rasterio.open(ZURICH) as src:
        data, meta = src.read(1), src.meta
    nocrs = tmp_path / "nocrs.tif"
    with rasterio.open(nocrs, "w", **{**meta, "crs": None}) as dst:
        dst.write(data, 1)
    with pytest.raises(FileFormatError, match="nocrs.tif: the DEM has no coordinate reference system"):
        read_dem(nocrs, bounds_lonlat(SPEC))
    wrong = tmp_path / "wrong.tif"  # degrees labelled as Swiss metres: the area lies nowhere in it
    with rasterio.open(wrong, "w", **{**meta, "crs": "EPSG:2056"}) as dst:
        dst.write(data, 1)
    with pytest.raises(FileFormatError, match="wrong.tif: the area .* is not covered"):
        read_dem(wrong, bounds_lonlat(SPEC))


def test_a_size_without_a_centre_is_the_extent_about_the_middle_of_the_points():
    """`fly --goal ... --size-m 1800,2600` without --centre: the grid is that big about the middle of start and
    goal (it was silently the points' box plus the margin)."""
    pts = [(47.3977, 8.5456), (47.4067, 8.5456)]
    west, south, east, north = bounds_lonlat(AreaSpec(cell_m=15.0, headroom_m=100.0, size_m=(1800.0, 2600.0), points=pts))
    boxed = bounds_lonlat(AreaSpec(cell_m=15.0, headroom_m=100.0, points=pts, margin_m=300.0))
    assert (north + south) / 2 == pytest.approx(47.4022) and (east + west) / 2 == pytest.approx(8.5456)
    assert (north - south) * 111_000 == pytest.approx(2600 + 4 * 15, rel=0.01)
    assert (east - west) * 111_000 * np.cos(np.radians(47.4022)) == pytest.approx(1800 + 4 * 15, rel=0.01)
    assert (boxed[2] - boxed[0]) < (east - west) / 2
