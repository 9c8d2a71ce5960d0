"""A typed integration with the generated Python client, as a UTM provider writes it: `.ci/run`
checks it with `mypy --strict` (no cast, no ignore) and runs it against a running server
(argument: its base URL). It fails to type-check when an operation stops returning its typed
model, and at run time when a typed field of the answer is missing."""

import json
import sys
from pathlib import Path

import httpx
from flightrisk_client import Client
from flightrisk_client.api.assessments import create_assessment
from flightrisk_client.api.catalog import list_sites
from flightrisk_client.models import (
    AssessmentRequest,
    AssessmentResponse,
    Distribution,
    Problem,
    Site,
)


def assess(client: Client, request: AssessmentRequest) -> AssessmentResponse:
    """The assessment, or an error naming the problem the server answered."""
    answer = create_assessment.sync(client=client, body=request)
    if isinstance(answer, Problem):
        raise RuntimeError(f"refused: {answer.title}: {answer.detail}")
    if answer is None:
        raise RuntimeError("no answer the client could parse")
    return answer


def mean_energy_kj(answer: AssessmentResponse) -> float:
    energy = answer.routes[0].energy_kj
    if not isinstance(energy, Distribution):
        raise RuntimeError("no completed run")
    mean: float = energy.mean
    return mean


def site_names(client: Client) -> list[str]:
    sites = list_sites.sync(client=client)
    if not isinstance(sites, list):
        raise RuntimeError(f"no site list: {sites!r}")
    return [s.name for s in sites if isinstance(s, Site)]


def main(base_url: str) -> None:
    client = Client(base_url=base_url, timeout=httpx.Timeout(120.0))
    root = Path(__file__).resolve().parent.parent
    body = json.loads((root / "examples/uniform-wind.json").read_text())
    body["routes"][0]["runs"] = 20
    answer = assess(client, AssessmentRequest.from_dict(body))
    energy = mean_energy_kj(answer)
    assert energy > 0, energy
    assert answer.routes[0].risk.cvar >= answer.routes[0].risk.var, answer.routes[0].risk
    assert "campus" in site_names(client)
    print(f"typed Python client: mean energy {energy:.1f} kJ")


if __name__ == "__main__":
    main(sys.argv[1])
