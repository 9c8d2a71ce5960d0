//! The OpenAPI 3.1 document, generated from the handlers and DTOs. Committed as
//! `openapi/flightrisk.json` (`flightrisk openapi > openapi/flightrisk.json`); a test fails when
//! the two differ.

use utoipa::Modify;
use utoipa::OpenApi;
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "flightrisk",
        // The contract's own semver, not the crate's: a breaking change (`api::contract`) bumps
        // the major; any other change the minor or patch; a release copies the document to
        // openapi/released/flightrisk-VERSION.json, which the next changes are checked against.
        version = "2.0.0",
        description = "Flight energy risk (CVaR) of multirotor routes: Monte Carlo flight simulation in CFD wind fields, a deep energy model trained on real Matrice 100 flights, and CVaR of a battery risk profile. SI units are named in every field.",
        license(name = "MIT", identifier = "MIT")
    ),
    servers((url = "/", description = "The server this document was fetched from, behind any proxy, host or port")),
    // The query parameters' enums, which no body references, and the webhook's body, which
    // only the operations' `callbacks` (added in `document`) reference.
    components(schemas(super::jobs::JobKindDto, super::jobs::ResultFormat, super::jobs::WebhookEvent)),
    modifiers(&BearerAuth, &RequestForms),
    tags(
        (name = "assessments", description = "Synchronous risk assessment of routes"),
        (name = "sweeps", description = "Coverage sweeps: CVaR maps of what a take-off point can reach and return from"),
        (name = "jobs", description = "Durable background jobs for large requests"),
        (name = "catalog", description = "Sites, vehicles and energy models"),
        (name = "operations", description = "Health, readiness and metrics"),
    )
)]
pub struct ApiDoc;

struct BearerAuth;

/// The named forms of the request schemas' `oneOf`s (`assess::dto::schemas::forms`).
struct RequestForms;

impl Modify for RequestForms {
    fn modify(&self, api: &mut utoipa::openapi::OpenApi) {
        let components = api.components.get_or_insert_with(Default::default);
        for (name, schema) in crate::assess::dto::schemas::forms() {
            components.schemas.insert(name.to_string(), schema);
        }
    }
}

impl Modify for BearerAuth {
    fn modify(&self, api: &mut utoipa::openapi::OpenApi) {
        let components = api.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
        );
    }
}

/// The document as served and committed: the derived one, with each one-item `oneOf` (utoipa's
/// wrapper for a referenced schema that carries a default) replaced by the reference itself.
/// Generators choke on an object default there (openapi-python-client dropped `POST
/// /v1/sweeps`), and the referenced schema states each field's default anyway.
pub fn document() -> serde_json::Value {
    let mut doc = serde_json::to_value(super::routes().into_openapi())
        .expect("the OpenAPI document serialises");
    unwrap_single_one_of(&mut doc);
    defaults_in_descriptions(&mut doc);
    security_at_the_top(&mut doc);
    add_webhook_callbacks(&mut doc);
    doc
}

/// The optional bearer key (required only where a deployment configures API keys) is declared
/// once, for the whole API, instead of on each operation: the same meaning, and generators
/// that read an operation's own list as "needs a key" (openapi-python-client then asks for an
/// `AuthenticatedClient` only) type the operations for a plain client too. Operations that take
/// no key at all (`[{}]`) say so with `[]`.
fn security_at_the_top(doc: &mut serde_json::Value) {
    let optional_bearer = serde_json::json!([{"bearer": []}, {}]);
    let Some(paths) = doc.get_mut("paths").and_then(|p| p.as_object_mut()) else {
        return;
    };
    for op in paths
        .values_mut()
        .filter_map(|item| item.as_object_mut())
        .flat_map(|item| item.values_mut())
        .filter_map(|op| op.as_object_mut())
    {
        match op.get("security") {
            Some(s) if *s == optional_bearer => {
                op.remove("security");
            }
            Some(s) if *s == serde_json::json!([{}]) => {
                op.insert("security".into(), serde_json::json!([]));
            }
            _ => {}
        }
    }
    doc["security"] = optional_bearer;
}

/// Moves every property's `default` into its description ("Default 100."). The server applies
/// each default itself, so a client may leave the field out; generators that read `default`
/// as "always present" (openapi-typescript's defaults make such a property required, in
/// requests too) would otherwise make every client send it.
fn defaults_in_descriptions(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(map) => {
            if let Some(serde_json::Value::Object(props)) = map.get_mut("properties") {
                for prop in props.values_mut() {
                    let Some(p) = prop.as_object_mut() else {
                        continue;
                    };
                    let Some(default) = p.remove("default") else {
                        continue;
                    };
                    let stated = p
                        .get("description")
                        .and_then(|d| d.as_str())
                        .is_some_and(|d| d.contains("Default"));
                    if !stated && !default.is_null() {
                        let text = p.get("description").and_then(|d| d.as_str()).unwrap_or("");
                        let sep = if text.is_empty() || text.ends_with('.') {
                            ""
                        } else {
                            "."
                        };
                        let space = if text.is_empty() { "" } else { " " };
                        p.insert(
                            "description".into(),
                            format!("{text}{sep}{space}Default {default}.").into(),
                        );
                    }
                }
            }
            map.values_mut().for_each(defaults_in_descriptions);
        }
        serde_json::Value::Array(items) => items.iter_mut().for_each(defaults_in_descriptions),
        _ => {}
    }
}

/// The POSTs that create jobs (each takes a `callback_url`), and what the server POSTs there.
const JOB_CREATING: [&str; 3] = ["/v1/assessment-jobs", "/v1/sweeps", "/v1/sites"];

/// Each job-creating operation's `callbacks`: the webhook POSTed to the request's
/// `callback_url` once the job is final (utoipa derives no callbacks).
fn add_webhook_callbacks(doc: &mut serde_json::Value) {
    let header = |name: &str, description: &str| {
        serde_json::json!({"name": name, "in": "header", "required": true,
                           "description": description, "schema": {"type": "string"}})
    };
    let webhook = serde_json::json!({
        "{$request.body#/callback_url}": {"post": {
            "summary": "The job is final (successful, failed or dismissed)",
            "description": "POSTed once the job is final; retried with backoff (5 s, tripling, at most 1 h apart, 12 attempts) until answered with a 2xx. Delivery is at least once: deduplicate on `Flightrisk-Delivery`. Verify `Flightrisk-Signature-256` against the raw body before trusting it. Redirects are not followed.",
            "parameters": [
                header("Flightrisk-Event", "`job.finished`"),
                header("Flightrisk-Delivery", "The job's id; the same on every attempt"),
                header("Flightrisk-Signature-256", "`sha256=` and the hex HMAC-SHA256 of the body's bytes under the server's webhook secret"),
            ],
            "requestBody": {"required": true, "content": {"application/json": {
                "schema": {"$ref": "#/components/schemas/WebhookEvent"}}}},
            "responses": {
                "2XX": {"description": "Delivered"},
                "4XX": {"description": "Not delivered: retried, as every answer but a 2xx is"},
                "5XX": {"description": "Not delivered: retried"}
            },
            // The receiver authenticates the sender by the signature, not by a scheme of ours.
            "security": []
        }}
    });
    for path in JOB_CREATING {
        if let Some(op) = doc.pointer_mut(&format!("/paths/{}/post", path.replace('/', "~1"))) {
            op["callbacks"] = serde_json::json!({ "jobFinished": webhook.clone() });
        }
    }
}

fn unwrap_single_one_of(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(map) => {
            let single = map
                .get("oneOf")
                .and_then(|o| o.as_array())
                .filter(|items| items.len() == 1 && items[0].get("$ref").is_some())
                .map(|items| items[0].clone());
            if let Some(reference) = single {
                map.remove("oneOf");
                if map.get("default").is_some_and(|d| d.is_object()) {
                    map.remove("default");
                }
                map.insert("$ref".into(), reference["$ref"].clone());
            }
            map.values_mut().for_each(unwrap_single_one_of);
        }
        serde_json::Value::Array(items) => items.iter_mut().for_each(unwrap_single_one_of),
        _ => {}
    }
}

/// The document as pretty JSON, ending with a newline (the committed file's form); built once
/// per process, as `GET /openapi.json` serves it on every call.
pub fn openapi_json() -> &'static str {
    static JSON: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    JSON.get_or_init(|| {
        let mut s =
            serde_json::to_string_pretty(&document()).expect("the OpenAPI document serialises");
        s.push('\n');
        s
    })
}
