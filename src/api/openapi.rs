//! The OpenAPI 3.1 document, generated from the handlers and DTOs. Committed as
//! `openapi/flightrisk.json` (`flightrisk openapi > openapi/flightrisk.json`); a test fails when
//! the two differ.

use super::{assessments, catalog, jobs, ops, problem, sweeps};
use crate::assess::dto;
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::{Modify, OpenApi};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "flightrisk",
        description = "Flight energy risk (CVaR) of multirotor routes: Monte Carlo flight simulation in CFD wind fields, a deep energy model trained on real Matrice 100 flights, and CVaR of a battery risk profile. SI units are named in every field.",
        license(name = "MIT")
    ),
    paths(
        assessments::create_assessment,
        assessments::create_assessment_job,
        sweeps::create_sweep,
        jobs::list_jobs,
        jobs::get_job,
        jobs::get_job_result,
        jobs::delete_job,
        catalog::list_sites,
        catalog::list_models,
        ops::healthz,
        ops::readyz,
        ops::metrics_text,
    ),
    components(schemas(
        dto::AssessmentRequest,
        dto::AssessmentResponse,
        crate::sweep::SweepRequest,
        crate::sweep::SweepResult,
        jobs::JobResult,
        jobs::ResultFormat,
        jobs::JobKind,
        problem::Problem,
        problem::ProblemField,
        jobs::JobStatusDto,
        crate::store::JobStatus,
        jobs::JobList,
        catalog::SiteDto,
        catalog::ModelDto,
        ops::Health,
    )),
    modifiers(&BearerAuth),
    tags(
        (name = "assessments", description = "Synchronous risk assessment of routes"),
        (name = "sweeps", description = "Coverage sweeps: CVaR maps of what a take-off point can reach and return from"),
        (name = "jobs", description = "Durable background jobs for large requests"),
        (name = "catalog", description = "Sites and energy models"),
        (name = "operations", description = "Health, readiness and metrics"),
    )
)]
pub struct ApiDoc;

struct BearerAuth;

impl Modify for BearerAuth {
    fn modify(&self, api: &mut utoipa::openapi::OpenApi) {
        let components = api.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
        );
    }
}

/// The document as pretty JSON, ending with a newline (the committed file's form).
pub fn openapi_json() -> String {
    let mut s = ApiDoc::openapi()
        .to_pretty_json()
        .expect("the OpenAPI document serialises");
    s.push('\n');
    s
}

/// The request example of the schema: `examples/uniform-wind.json`.
pub fn example_request() -> serde_json::Value {
    serde_json::from_str(include_str!("../../examples/uniform-wind.json"))
        .expect("examples/uniform-wind.json is JSON")
}

/// Its response, from `flightrisk assess examples/uniform-wind.json --threads 1`.
pub fn example_response() -> serde_json::Value {
    serde_json::from_str(include_str!("../../examples/uniform-wind.response.json"))
        .expect("examples/uniform-wind.response.json is JSON")
}
