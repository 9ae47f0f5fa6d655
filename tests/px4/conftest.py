"""The PX4 tier: tests marked ``px4`` fly against real PX4 SITL instances (SIH quadrotor), started from a PX4
build whose folder ``$FM2GCS_PX4_BUILD`` names (``.../PX4-Autopilot/build/px4_sitl_default``, built
elsewhere: the project holds no PX4 code nor a recipe that builds it). Without it they are skipped.
``$FM2GCS_PX4_SPEED`` (default 4) is PX4_SIM_SPEED_FACTOR, the ground station's ``--speed`` with it."""

import os
from pathlib import Path

import numpy as np
import pytest

from gcs.protocol.geo import EnuFrame, GeoPoint
from tests.px4.instances import start_instances, stop_instances, wait_booted

#: PX4's default home (its init scripts), where the instances stand unless a test places them.
PX4_HOME = (47.397742, 8.545594, 488.0)
SPEED = float(os.environ.get("FM2GCS_PX4_SPEED", "4"))


def pytest_collection_modifyitems(config, items):
    if os.environ.get("FM2GCS_PX4_BUILD"):
        return
    skip = pytest.mark.skip(reason="PX4 tier: set FM2GCS_PX4_BUILD to a built PX4 (build/px4_sitl_default)")
    for item in items:
        if "px4" in item.keywords:
            item.add_marker(skip)


def layout(spacing_m: float, n: int = 3, home=PX4_HOME) -> list[tuple[float, float, float]]:
    """``n`` homes on a line east of ``home``, ``spacing_m`` apart (0: all at one spot)."""
    f = EnuFrame(GeoPoint(*home))
    return [tuple(float(v) for v in f.to_geodetic(np.array([spacing_m * i, 0.0, 0.0]))) for i in range(n)]


@pytest.fixture
def px4_instances(tmp_path, request):
    """Start the instances of ``request.param`` (a layout) and wait until each is ready; stopped after."""
    homes = getattr(request, "param", None) or layout(5.0)  # the paper's terrain matches PX4's flat ground there
    insts = start_instances(Path(os.environ["FM2GCS_PX4_BUILD"]), homes, tmp_path / "px4", SPEED)
    try:
        wait_booted(insts, 120)
        yield insts
    finally:
        stop_instances(insts)


from tests.gcs.service.conftest import broker  # noqa: E402,F401 (a fixture: the serve test's mosquitto)
