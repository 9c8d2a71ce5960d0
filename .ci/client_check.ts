// A TypeScript client of the contract as an integrator writes it: the types openapi-typescript
// generates with its default options (`openapi-typescript openapi/flightrisk.json -o
// flightrisk.d.ts`), `tsc --strict`, and fetch. `.ci/run` compiles it beside the generated
// types and runs it against a running server (argument: its base URL): it fails to compile when
// a request needs a field the server does not, and fails at run time when a typed field of an
// answer is missing.
import type { components } from "./flightrisk";

type Schemas = components["schemas"];
const base = process.argv[2];

async function call<T>(method: string, path: string, expected: number, body?: unknown): Promise<T> {
  const r = await fetch(base + path, {
    method,
    headers: body === undefined ? {} : { "content-type": "application/json" },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const text = await r.text();
  if (r.status !== expected) {
    throw new Error(`${method} ${path}: ${r.status}, expected ${expected}: ${text.slice(0, 300)}`);
  }
  return JSON.parse(text) as T;
}

function check(ok: boolean, what: string): void {
  if (!ok) {
    throw new Error(what);
  }
}

/** What a finished job's result says, by its kind (the union's discriminator). */
function summary(result: Schemas["JobResult"]): string {
  switch (result.kind) {
    case "assessment":
      return `mean energy ${result.routes[0].energy_kj?.mean} kJ`;
    case "sweep":
      return `${result.goals.length} goals, ${result.covered_goal_fraction} covered`;
    case "site_build":
      return `site ${result.site}`;
    case "vehicle_fit":
      return `vehicle ${result.vehicle}`;
  }
}

async function main(): Promise<void> {
  // Only the fields a dispatcher sets: every default is the server's.
  const request: Schemas["AssessmentRequest"] = {
    routes: [
      {
        waypoints: [
          { east_m: 0, north_m: 0, alt_m: 0 },
          { east_m: 0, north_m: 0, alt_m: 40 },
          { east_m: 600, north_m: 0, alt_m: 40, hover_s: 5 },
          { east_m: 0, north_m: 0, alt_m: 40 },
          { east_m: 0, north_m: 0, alt_m: 0 },
        ],
        wind: { direction_from_deg: { mean: 270 }, speed_mps: { mean: 4 } },
        runs: 20,
        seed: 1,
      },
    ],
  };
  const answer = await call<Schemas["AssessmentResponse"]>("POST", "/v1/assessments", 200, request);
  const route: Schemas["RouteAssessment"] = answer.routes[0];
  check(route.completed_runs === 20, `completed runs ${route.completed_runs}`);
  check((route.energy_kj?.mean ?? 0) > 0, "an energy mean");
  check(route.risk.cvar >= route.risk.var, "CVaR at least VaR");

  const sites = await call<Schemas["Site"][]>("GET", "/v1/sites", 200);
  check(sites.some((s) => s.name === "campus"), "the campus site listed");

  const sweep: Schemas["SweepRequest"] = {
    site: "campus",
    takeoff: { east_m: -60, north_m: -80 },
    radius_m: 60,
    goals: 3,
    runs_per_goal: 10,
    seed: 1,
  };
  let job = await call<Schemas["Job"]>("POST", "/v1/sweeps", 202, sweep);
  for (let i = 0; i < 600 && job.status !== "successful"; i++) {
    check(job.status !== "failed" && job.status !== "dismissed", `sweep job ${job.status}`);
    await new Promise((done) => setTimeout(done, 500));
    job = await call<Schemas["Job"]>("GET", `/v1/jobs/${job.id}`, 200);
  }
  const result = await call<Schemas["JobResult"]>("GET", `/v1/jobs/${job.id}/result`, 200);
  check(result.kind === "sweep" && result.goals.length === 3, `sweep result: ${summary(result)}`);
  console.log(`TypeScript client: ${summary(answer)}; ${summary(result)}`);
}

main().catch((e: unknown) => {
  console.error(e);
  process.exit(1);
});
