"""QGroundControl ``.plan`` files: read, written, read back; every bad file one line naming the field."""

import copy
import json
import math

import pytest

from gcs.errors import GcsError
from gcs.files.qgc_plan import load_plan, parse_plan, plan_to_json, save_plan
from gcs.protocol.geo import GeoPoint

QGC_PLAN = {
    "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
    "geoFence": {"circles": [{"circle": {"center": [47.3979, 8.5457], "radius": 30.5}, "inclusion": False,
                              "version": 1}],
                 "polygons": [{"inclusion": True, "polygon": [[47.397, 8.544], [47.399, 8.544], [47.399, 8.547],
                                                              [47.397, 8.547]], "version": 1}],
                 "version": 2},
    "mission": {"cruiseSpeed": 15, "firmwareType": 12, "globalPlanAltitudeMode": 1, "hoverSpeed": 5,
                "items": [
                    {"AMSLAltAboveTerrain": None, "Altitude": 15, "AltitudeMode": 1, "autoContinue": True,
                     "command": 22, "doJumpId": 1, "frame": 3, "params": [0, 0, 0, None, 47.3978, 8.5456, 15],
                     "type": "SimpleItem"},
                    {"AMSLAltAboveTerrain": None, "Altitude": 15, "AltitudeMode": 1, "autoContinue": True,
                     "command": 16, "doJumpId": 2, "frame": 3, "params": [0, 0, 0, None, 47.3981, 8.5459, 15],
                     "type": "SimpleItem"},
                    {"autoContinue": True, "command": 20, "doJumpId": 3, "frame": 2,
                     "params": [0, 0, 0, 0, 0, 0, 0], "type": "SimpleItem"}],
                "plannedHomePosition": [47.397742, 8.545594, 488.0], "vehicleType": 2, "version": 2},
    "rallyPoints": {"points": [[47.3985, 8.5461, 25.0]], "version": 2},
}


def test_plan_import_export_round_trip(tmp_path):
    plan = parse_plan(json.dumps(QGC_PLAN))
    assert [i.command for i in plan.mission] == [22, 16, 20] and math.isnan(plan.mission[0].params[3])
    assert plan.mission[1].x == 473981000 and plan.mission[1].frame == 3 and plan.mission[1].z == 15
    assert [i.command for i in plan.fence] == [5001] * 4 + [5004] and plan.fence[-1].params[0] == 30.5
    assert plan.rally[0].z == 25.0 and plan.home == GeoPoint(47.397742, 8.545594, 488.0)
    path = save_plan(plan, tmp_path / "out.plan")
    again = load_plan(path)
    for a, b in zip(plan.mission + plan.fence + plan.rally, again.mission + again.fence + again.rally):
        assert a.kept_as(b)
    doc = plan_to_json(again)
    assert doc["geoFence"]["polygons"][0]["polygon"] == QGC_PLAN["geoFence"]["polygons"][0]["polygon"]
    assert doc["geoFence"]["circles"][0]["circle"] == QGC_PLAN["geoFence"]["circles"][0]["circle"]
    assert doc["rallyPoints"]["points"] == QGC_PLAN["rallyPoints"]["points"]
    assert [i["params"] for i in doc["mission"]["items"]] == [i["params"] for i in QGC_PLAN["mission"]["items"]]


@pytest.mark.parametrize("text, why", [
    ("{not json", "not JSON"),
    ('{"fileType": "Mission"}', "not a QGroundControl plan"),
    (json.dumps({**QGC_PLAN, "mission": {"items": [{"type": "ComplexItem", "complexItemType": "survey"}]}}),
     "only simple items"),
    (json.dumps({**QGC_PLAN, "mission": {"items": [{"type": "SimpleItem", "command": 16, "frame": 3}]}}),
     "missing 'params'"),
    (json.dumps({**QGC_PLAN, "geoFence": {"polygons": [{"polygon": [[1, 2]]}]}}), "needs 3 vertices"),
])
def test_bad_plans_are_one_line_errors(text, why):
    with pytest.raises(GcsError, match=why) as e:
        parse_plan(text, "x.plan")
    assert "\n" not in str(e.value)




def _mutated(change) -> str:
    doc = copy.deepcopy(QGC_PLAN)
    change(doc)
    return json.dumps(doc)  # Python's json writes NaN and Infinity, as some tools do


def _bow_tie(polygon):
    """The polygon's first four vertices with the middle two swapped: its edges cross."""
    a, b, c, d = polygon[:4]
    return [a, c, b, d]


def _wp(doc):
    return doc["mission"]["items"][1]


@pytest.mark.parametrize("change, why", [
    (lambda d: d["mission"].update(items=[1]), "mission item 0: is 1, not an item object"),
    (lambda d: _wp(d)["params"].__setitem__(0, math.inf), "mission item 1: param1 is infinite"),
    (lambda d: _wp(d)["params"].__setitem__(4, math.nan), "mission item 1: command 16 needs a latitude"),
    (lambda d: _wp(d)["params"].__setitem__(4, None), "mission item 1: command 16 needs a latitude"),
    (lambda d: _wp(d)["params"].__setitem__(4, 95), "mission item 1: latitude 95.0, longitude 8.5459 is no place"),
    (lambda d: _wp(d)["params"].__setitem__(5, 1000), "is no place on Earth"),
    (lambda d: _wp(d)["params"].__setitem__(6, math.inf), "mission item 1: the altitude is not finite"),
    (lambda d: _wp(d).update(command=70000), "mission item 1: command 70000 is not an integer from 0 to 65535"),
    (lambda d: _wp(d).update(frame="3"), "mission item 1: frame '3' is not an integer"),
    (lambda d: _wp(d).update(params=[0] * 6), "mission item 1: an item needs a list of 7 params"),
    (lambda d: d.update(mission=[]), "the plan: mission is a list, not an object"),
    (lambda d: d["geoFence"]["polygons"][0]["polygon"][0].__setitem__(0, math.inf), "geoFence polygon 0: coordinate"),
    (lambda d: d["geoFence"]["polygons"][0].update(polygon=_bow_tie(d["geoFence"]["polygons"][0]["polygon"])),
     "geoFence polygon 0: the polygon is not simple (Self-intersection"),
    (lambda d: d["geoFence"]["circles"][0]["circle"].update(radius=-1), "geoFence circle 0: radius -1.0"),
    (lambda d: d["rallyPoints"]["points"][0].__setitem__(0, "x"), "rally point 0: 'x' is not a number"),
    (lambda d: d["rallyPoints"].update(points=[[1, 2]]), "rally point 0: "),
])
def test_every_bad_field_is_named(change, why):
    with pytest.raises(GcsError) as e:
        parse_plan(_mutated(change), "x.plan")
    assert str(e.value).startswith("x.plan: ") and why in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_deeply_nested_json_is_one_line():
    with pytest.raises(GcsError, match="nested too deeply"):
        parse_plan('{"fileType": "Plan", "mission": ' + "[" * 100000 + "]" * 100000 + "}", "x.plan")
