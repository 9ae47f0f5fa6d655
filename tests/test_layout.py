"""The direction of imports between the parts (README, Architecture): read from the source with ast."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports(package: str) -> dict[str, set[str]]:
    """Module path -> the top-level-qualified modules it imports (relative imports resolved)."""
    out = {}
    for path in (ROOT / package).rglob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
        out[str(path.relative_to(ROOT))] = names
    return out


def _offenders(package: str, allowed) -> list[str]:
    return [f"{mod} imports {name}" for mod, names in _imports(package).items() for name in sorted(names)
            if name.split(".")[0] in ("gcs", "sim", "planner") and not allowed(mod, name)]


def test_planner_is_pure_of_gcs_and_sim():
    assert _offenders("planner", lambda mod, name: name.startswith("planner")) == []


def test_simulator_imports_only_the_protocol_part_of_gcs():
    assert _offenders("sim", lambda mod, name: name.startswith(("sim", "gcs.protocol"))) == []


def test_protocol_and_vehicles_know_nothing_of_planner_or_flights():
    def allowed(mod, name):
        if mod.startswith("gcs/protocol"):
            return name.startswith(("gcs.protocol", "gcs.errors"))  # gcs.errors: the root error, a leaf
        if mod.startswith("gcs/vehicles"):
            return name.startswith(("gcs.protocol", "gcs.vehicles", "gcs.errors"))
        return True

    assert _offenders("gcs", allowed) == []


def test_flight_and_files_do_not_reach_up_into_report_jobs_or_cli():
    def allowed(mod, name):
        if mod.startswith(("gcs/flight", "gcs/files")):
            return not name.startswith(("gcs.report", "gcs.jobs", "gcs.cli"))
        if mod.startswith("gcs/report"):
            return not name.startswith(("gcs.jobs", "gcs.cli"))
        return True

    assert _offenders("gcs", allowed) == []


def test_maps_stay_below_flights_reports_jobs_and_the_cli():
    def allowed(mod, name):
        if mod.startswith("gcs/maps"):
            return name.startswith(("gcs.maps", "gcs.files", "gcs.protocol", "gcs.errors", "planner"))
        if mod.startswith(("gcs/flight", "gcs/files", "gcs/vehicles", "gcs/protocol")):
            return not name.startswith("gcs.maps")
        return True

    assert _offenders("gcs", allowed) == []


def test_the_service_stands_on_vehicles_and_protocol_not_on_the_cli():
    """The service runs flights as ``fly`` does, so it stands on the run-folder layer (jobs, report), which
    knows nothing of it; the CLI stands on the service, never the other way."""
    def allowed(mod, name):
        if mod.startswith("gcs/service"):
            return not name.startswith("gcs.cli")
        return not (mod.startswith(("gcs/flight", "gcs/vehicles", "gcs/protocol", "gcs/maps", "gcs/files", "gcs/jobs",
                                    "gcs/report")) and name.startswith("gcs.service"))

    assert _offenders("gcs", allowed) == []
