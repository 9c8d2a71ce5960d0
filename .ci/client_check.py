"""Calls every operation of the OpenAPI document through a client generated from it, as a UTM
integrator would: `openapi-python-client generate --path openapi/flightrisk.json --config
openapi/python-client.yaml` (PNGs read as bytes), then this
script against a running server (argument: its base URL). Fails on any operation that the
generated client cannot call or whose answer it cannot parse."""

import copy
import io
import json
import os
import re
import sys
import tarfile
import time
from pathlib import Path

from geojson_rewind import rewind

from flightrisk_client import Client
from flightrisk_client.api.assessments import create_assessment
from flightrisk_client.api.catalog import (
    create_site,
    create_vehicle,
    delete_vehicle,
    get_site,
    get_vehicle,
    get_wind_map,
    list_models,
    list_sites,
    list_vehicles,
)
from flightrisk_client.api.jobs import (
    create_assessment_job,
    delete_job,
    get_job,
    get_job_map_geojson,
    get_job_map_png,
    get_job_result,
    list_jobs,
)
from flightrisk_client.api.operations import healthz, metrics_text, readyz
from flightrisk_client.api.sweeps import create_sweep
from flightrisk_client.models import (
    AssessmentRequest,
    AssessmentResponse,
    SiteBuildRequest,
    SiteBuildResult,
    SweepRequest,
    SweepResult,
)
from flightrisk_client.types import File
import flightrisk_client.models as generated

# Every form of a oneOf is a named schema, so no class is numbered (`...Type0`, `...Type1`).
anonymous = [name for name in dir(generated) if re.search(r"Type\d+$", name)]
assert not anonymous, f"generated classes without a schema's name: {anonymous}"

root = Path(__file__).resolve().parent.parent
client = Client(base_url=sys.argv[1], timeout=120)
called = set()


def call(operation, module, expected, **kwargs):
    """One operation: the status it must answer and the parsed body."""
    r = module.sync_detailed(client=client, **kwargs)
    assert r.status_code == expected, (operation, r.status_code, r.content[:500])
    if r.parsed is None and expected != 204 and operation != "metrics_text":
        raise AssertionError(f"{operation}: the generated client did not parse {r.content[:300]!r}")
    called.add(operation)
    return r.parsed


assert call("healthz", healthz, 200).status == "ok"
assert call("readyz", readyz, 200).status == "ok"
sites = call("list_sites", list_sites, 200)
assert any(s.name == "campus" for s in sites), sites
models = call("list_models", list_models, 200)
assert models, models
vehicles = call("list_vehicles", list_vehicles, 200)
assert [v.name for v in vehicles] == ["m100"], vehicles
m100 = call("get_vehicle", get_vehicle, 200, name="m100")
assert m100.envelope.payload_kg == [0.0, 0.5] and m100.energy_models[0].name == "s-tcn", m100

# An upload of real flights (the shared data's sheet and its first 12 triangle flights): checked
# in full, then refused by this server, built without `--features train`.
data = Path(os.environ.get("FLIGHTRISK_DATA_DIR", root.parent / "shared/data")) / "m100-energy"
sheet = (data / "flight-sheet.csv").read_text().splitlines()[1:]
triangle = [row.split(",")[0] for row in sheet if row.split(",")[1] == "5"]
archive = io.BytesIO()
with tarfile.open(fileobj=archive, mode="w:gz") as tar:
    tar.add(data / "flight-sheet.csv", arcname="fleet/flight-sheet.csv")
    for flight in [f for f in triangle if (data / f"flights/{f}.csv").is_file()][:12]:
        tar.add(data / f"flights/{flight}.csv", arcname=f"fleet/flights/{flight}.csv")
upload = File(payload=io.BytesIO(archive.getvalue()), mime_type="application/octet-stream")
refused = call("create_vehicle", create_vehicle, 501, body=upload, name="ci-quad")
assert "--features train" in refused.detail, refused
assert "compiled" in call("delete_vehicle", delete_vehicle, 409, name="m100").detail

request = json.loads((root / "examples/uniform-wind.json").read_text())
request["routes"][0]["runs"] = 20
typed = AssessmentRequest.from_dict(request).routes[0]
assert isinstance(typed.waypoints[0], generated.LocalWaypoint), type(typed.waypoints[0])
adaptive = dict(request["routes"][0], runs={"target_cvar_halfwidth": 0.01, "max": 2000})
assert isinstance(AssessmentRequest.from_dict({"routes": [adaptive]}).routes[0].runs, generated.AdaptiveRuns)
answer = call("create_assessment", create_assessment, 200, body=AssessmentRequest.from_dict(request))
route = answer.routes[0]
assert route.completed_runs == 20 and route.energy_kj.mean > 0, route

# A long job and one queued behind it (one job worker), both cancelled at once.
long = json.loads(json.dumps(request))
long["routes"][0]["runs"] = 1000
running = call("create_assessment_job", create_assessment_job, 202, body=AssessmentRequest.from_dict(long))
queued = call("create_assessment_job", create_assessment_job, 202, body=AssessmentRequest.from_dict(long))
for j in (queued, running):
    assert call("delete_job", delete_job, 200, id=j.id).status.value == "dismissed"

job = call("create_assessment_job", create_assessment_job, 202, body=AssessmentRequest.from_dict(request))
sweep = {
    "site": "campus", "takeoff": {"east_m": -60.0, "north_m": -80.0}, "radius_m": 60.0,
    "goals": 3, "runs_per_goal": 10, "battery": {"usable_energy_kj": 120.0}, "seed": 1,
    "mission": {"cruise_alt_m": 25.0, "band_m": 3.0, "planner": {"batch_size": 50, "max_batches": 10}},
}
sweep_job = call("create_sweep", create_sweep, 202, body=SweepRequest.from_dict(sweep))
# A site from the GeoJSON example, with the seconds-long mesh (the server has OpenFOAM).
buildings = json.loads((root / "examples/sites/campus-corner.geojson").read_text())
build = {"name": "ci-corner", "buildings": {"format": "geojson", "content": buildings}, "tiny": True}
site_job = call("create_site", create_site, 202, body=SiteBuildRequest.from_dict(build))

# Each result comes back typed (JobResult is a union on `kind`), with its figures.
typed = {
    job.id: (AssessmentResponse, lambda r: r.routes[0].completed_runs == 20 and r.routes[0].energy_kj.mean > 0),
    sweep_job.id: (SweepResult, lambda r: r.site == "campus" and len(r.goals) == 3 and r.coverage_km2 >= 0),
    site_job.id: (SiteBuildResult, lambda r: r.site == "ci-corner" and r.cells > 0),
}
for j in (job, sweep_job, site_job):
    deadline = time.time() + 300
    while True:
        status = call("get_job", get_job, 200, id=j.id)
        if status.status.value in ("successful", "failed") or time.time() > deadline:
            break
        time.sleep(0.5)
    assert status.status.value == "successful", status
    result = call("get_job_result", get_job_result, 200, id=j.id)
    kind, figures = typed[j.id]
    assert isinstance(result, kind) and result.kind.value == status.kind.value, (kind, result)
    assert figures(result), result
# The sweep's map: GeoJSON typed (a point per goal, the take-off, the contour), PNG as bytes.
geojson = call("get_job_map_geojson", get_job_map_geojson, 200, id=sweep_job.id)
kinds = [f.properties.kind.value for f in geojson.features]
assert geojson.type_.value == "FeatureCollection" and kinds.count("goal") == 3, kinds
assert "takeoff" in kinds and "coverage_contour" in kinds and "planned_path" in kinds, kinds
# As a GIS reads it: every feature an id of its own, and the rings as RFC 7946's right-hand
# rule says (geojson-rewind, a third party's winding check: rewinding changes nothing).
raw = json.loads(get_job_map_geojson.sync_detailed(client=client, id=sweep_job.id).content)
ids = [f["id"] for f in raw["features"]]
assert len(set(ids)) == len(ids) == len(raw["features"]), ids
assert rewind(copy.deepcopy(raw)) == raw, "the contour's rings do not follow the right-hand rule"
png = call("get_job_map_png", get_job_map_png, 200, id=sweep_job.id)
assert png.payload.read().startswith(b"\x89PNG")
assert call("get_job_map_png", get_job_map_png, 406, id=job.id).status == 406

site = call("get_site", get_site, 200, name="ci-corner")
assert site.site.name == "ci-corner" and len(site.convergence) == 2, site
png = get_wind_map.sync_detailed(client=client, name="ci-corner", height_m=10.0)
assert png.status_code == 200 and png.content.startswith(b"\x89PNG"), (png.status_code, png.content[:100])
called.add("get_wind_map")

page = call("list_jobs", list_jobs, 200, limit=10)
assert {job.id, sweep_job.id} <= {j.id for j in page.jobs}, page
text = metrics_text.sync_detailed(client=client)
assert text.status_code == 200 and b"flightrisk_http_requests_total" in text.content
called.add("metrics_text")

document = json.loads((root / "openapi/flightrisk.json").read_text())
operations = {op["operationId"] for path in document["paths"].values() for op in path.values()}
missing = operations - called
assert not missing, f"operations the check did not call: {sorted(missing)}"
print(f"generated client: {len(called)} of {len(operations)} operations called and parsed")
