"""Bad ground: a DEM that does not cover the area, the wrong CRS, nodata everywhere, a corrupt or truncated
file, a start in a no-fly zone, a zone file that is not GeoJSON, a self-intersecting polygon, a zone that
closes the way: one line naming the file and the problem, exit 2, nothing written, nothing armed."""

import json

import numpy as np
import pytest
import rasterio

from tests.gcs.cli.test_bad_input import UDP, assert_refused
from tests.gcs.maps.test_dem import ZURICH


def _files(t):
    with rasterio.open(ZURICH) as src:
        data, meta = src.read(1), src.meta
    with rasterio.open(t / "lv95_label.tif", "w", **{**meta, "crs": "EPSG:2056"}) as dst:
        dst.write(data, 1)  # degrees labelled as Swiss metres
    with rasterio.open(t / "nodata.tif", "w", **meta) as dst:
        dst.write(np.full_like(data, meta["nodata"]), 1)
    (t / "truncated.tif").write_bytes(ZURICH.read_bytes()[:5000])
    (t / "text.txt").write_text("not a raster")

    def square(lon0, lat0, d, **props):
        ring = [[lon0, lat0], [lon0 + d, lat0], [lon0 + d, lat0 + d], [lon0, lat0 + d], [lon0, lat0]]
        return {"type": "Feature", "properties": props, "geometry": {"type": "Polygon", "coordinates": [ring]}}

    fc = lambda *f: json.dumps({"type": "FeatureCollection", "features": list(f)})  # noqa: E731
    (t / "at_start.geojson").write_text(fc(square(8.5440, 47.3970, 0.002, name="school")))
    (t / "wall.geojson").write_text(fc(square(8.5500, 47.3880, 0.002, name="wall"), square(8.5500, 47.3900, 0.002),
                                       {"type": "Feature", "properties": {"name": "long wall"}, "geometry": {
                                           "type": "Polygon", "coordinates": [[[8.550, 47.380], [8.552, 47.380],
                                                                               [8.552, 47.420], [8.550, 47.420],
                                                                               [8.550, 47.380]]]}}))
    (t / "bow.geojson").write_text(fc({"type": "Feature", "properties": {"name": "bow"}, "geometry": {
        "type": "Polygon", "coordinates": [[[8.55, 47.39], [8.56, 47.40], [8.56, 47.39], [8.55, 47.40], [8.55, 47.39]]]}}))


GEO = ["--start", "47.3977,8.5456,40", "--goal", "47.3977,8.5640,40"]
Z = str(ZURICH)
TABLE = [
    (["plan", "--out", "{t}/p", "--dem", Z, "--start", "46.0,7.0,40", "--goal", "46.01,7.0,40"],
     "zurich_srtm_1arcsec.tif: the area 45.99"),
    (["plan", "--out", "{t}/p", "--dem", "{t}/lv95_label.tif", *GEO], "lv95_label.tif: the area 47.39"),
    (["plan", "--out", "{t}/p", "--dem", "{t}/nodata.tif", *GEO], "nodata.tif: holds no heights in the area"),
    (["plan", "--out", "{t}/p", "--dem", "{t}/truncated.tif", *GEO], "truncated.tif: cannot read as a DEM"),
    (["plan", "--out", "{t}/p", "--dem", "{t}/text.txt", *GEO], "text.txt: cannot read as a DEM"),
    (["plan", "--out", "{t}/p", "--dem", "{t}/none.tif", *GEO], "argument --dem: '{t}/none.tif': no such file"),
    (["plan", "--out", "{t}/p", "--dem", Z, *GEO, "--zones", "{t}/at_start.geojson"],
     "the start (20, 20, 5) is inside exclusion zone 'school' (with the clearance of 15 m)"),
    (["plan", "--out", "{t}/p", "--dem", Z, *GEO, "--zones", "{t}/wall.geojson"],
     "no way from the start (20, 20, 5) to the goal (112, 20, 11): closed by exclusion zone 'long wall'"),
    (["plan", "--out", "{t}/p", "--dem", Z, *GEO, "--zones", "{t}/text.txt"], "text.txt: not GeoJSON"),
    (["plan", "--out", "{t}/p", "--dem", Z, *GEO, "--zones", "{t}/bow.geojson"],
     "bow.geojson: feature 0 ('bow'): the polygon is not simple (Self-intersection"),
    (["plan", "--out", "{t}/p", "--dem", Z, *GEO, "--zones", "{t}/none.geojson"], "argument --zones: '{t}/none.geojson': no such file"),
    (["plan", "--out", "{t}/p", *GEO], "--start as LAT,LON,HEIGHT_AGL_M needs --dem"),
    (["plan", "--out", "{t}/p", "--dem", Z, "--start", "95.0,8.5,40", "--goal", "1,2,3"], "argument --start"),
    (["plan", "--out", "{t}/p", "--dem", Z, "--start", "47.39,8.54,-5", "--goal", "1,2,3"], "argument --start"),
    (["plan", "--out", "{t}/p", "--dem", Z, *GEO, "--size-m", "-5"], "argument --size-m"),
    (["plan", "--out", "{t}/p", "--dem", Z, *GEO, "--cell-m", "0.01"], "more than 4,000,000"),
    (["plan", "--out", "{t}/p", "--dem", Z, *GEO, "--max-void-px", "x"], "argument --max-void-px"),
    (["plan", "--out", "{t}/p", "--dem", Z, "--start", "1,1,5", "--goal", "10,10,5"],
     "grid indices on a DEM need --centre and --size-m"),
    (["fly", "--connect", UDP, "--dem", "{t}/truncated.tif", *GEO], "truncated.tif: cannot read as a DEM"),
    (["fly", "--connect", UDP, "--dem", Z, *GEO, "--zones", "{t}/at_start.geojson"], "inside exclusion zone 'school'"),
    (["fly", "--connect", UDP, "--dem", Z, *GEO, "--origin", "47.3,8.5,0"], "--dem places the grid itself"),
    (["fly", "--connect", UDP, "--zones", "{t}/wall.geojson"], "--zones needs --dem"),
    (["sim", "--dem", "{t}/nodata.tif", "--home", "47.397742,8.545594,0"], "nodata.tif: holds no heights"),
]


@pytest.mark.parametrize("args, why", TABLE, ids=[" ".join(a)[:70] for a, _ in TABLE])
def test_bad_ground_is_one_line_exit_2_and_writes_nothing(tmp_path, args, why):
    _files(tmp_path)
    assert_refused(tmp_path, args, why)
