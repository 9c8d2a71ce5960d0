//! Breaking changes between two versions of the OpenAPI contract, found on the parsed
//! documents: what a client generated from the old one would no longer get right. No diff
//! tool for OpenAPI 3.1 installs from the registries CI reaches (oasdiff is a Go binary), so
//! the rules that matter to this contract's integrators are written here and tested.
//!
//! A request schema breaks clients when it accepts less than before: an operation or status
//! gone, a property newly required, one dropped from a closed object, a type, enum value or
//! alternative no longer accepted, a bound tightened. A response schema breaks them when it
//! promises less or more than before: a required property dropped or made optional, a type,
//! enum value or alternative that was not there.

use serde_json::Value;
use std::collections::BTreeSet;

/// The breaking changes from `old` to `new`, each a sentence naming where it is.
pub fn breaking_changes(old: &Value, new: &Value) -> Vec<String> {
    let mut cx = Compare {
        old,
        new,
        out: Vec::new(),
        seen: BTreeSet::new(),
    };
    let methods = ["get", "put", "post", "delete", "patch"];
    for (path, old_item) in old["paths"].as_object().into_iter().flatten() {
        for method in methods {
            let Some(old_op) = old_item.get(method) else {
                continue;
            };
            let at = format!("{} {path}", method.to_uppercase());
            let Some(new_op) = new["paths"].get(path).and_then(|i| i.get(method)) else {
                cx.out.push(format!("{at}: the operation was removed"));
                continue;
            };
            cx.operation(&at, old_op, new_op);
        }
    }
    cx.out
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Side {
    Request,
    Response,
}

struct Compare<'a> {
    old: &'a Value,
    new: &'a Value,
    out: Vec<String>,
    /// Pairs of components already compared on a side (recursive schemas).
    seen: BTreeSet<(String, String, Side)>,
}

impl Compare<'_> {
    fn operation(&mut self, at: &str, old: &Value, new: &Value) {
        let params = |op: &Value| -> Vec<(String, bool)> {
            op["parameters"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|p| {
                    let name = format!(
                        "{} parameter `{}`",
                        p["in"].as_str().unwrap_or(""),
                        p["name"].as_str().unwrap_or("")
                    );
                    (name, p["required"].as_bool().unwrap_or(false))
                })
                .collect()
        };
        let old_params = params(old);
        for (name, required) in params(new) {
            let was = old_params.iter().find(|(n, _)| *n == name);
            if required && !was.is_some_and(|(_, r)| *r) {
                self.out.push(format!("{at}: the {name} is newly required"));
            }
        }
        if old.get("requestBody").is_some() {
            self.media(
                &format!("{at} request"),
                &old["requestBody"],
                &new["requestBody"],
                Side::Request,
            );
        }
        for (status, old_resp) in old["responses"].as_object().into_iter().flatten() {
            let Some(new_resp) = new["responses"].get(status) else {
                if status.starts_with('2') {
                    self.out
                        .push(format!("{at}: the {status} response was removed"));
                }
                continue;
            };
            self.media(
                &format!("{at} {status}"),
                old_resp,
                new_resp,
                Side::Response,
            );
        }
    }

    /// Each media type's schema (`application/json`, `application/geo+json`, ...), named by
    /// its type where there are several.
    fn media(&mut self, at: &str, old: &Value, new: &Value, side: Side) {
        let content = old["content"].as_object().into_iter().flatten();
        let several = old["content"].as_object().is_some_and(|c| c.len() > 1);
        for (media, old_media) in content {
            let at = if several || media != "application/json" {
                format!("{at} {media}")
            } else {
                at.to_string()
            };
            if old_media["schema"].is_null() {
                continue;
            }
            match new["content"].get(media) {
                Some(new_media) => {
                    self.schema(&at, &old_media["schema"], &new_media["schema"], side);
                }
                None => self
                    .out
                    .push(format!("{at}: the media type is no longer offered")),
            }
        }
    }

    /// `schema` with its `$ref` followed, and the component's name.
    fn resolve<'d>(doc: &'d Value, schema: &'d Value) -> (&'d Value, Option<String>) {
        match schema["$ref"].as_str() {
            Some(r) => {
                let name = r.rsplit('/').next().unwrap_or(r).to_string();
                (&doc["components"]["schemas"][&name], Some(name))
            }
            None => (schema, None),
        }
    }

    fn schema(&mut self, at: &str, old: &Value, new: &Value, side: Side) {
        let (old, old_name) = Self::resolve(self.old, old);
        let (new, new_name) = Self::resolve(self.new, new);
        if old.is_null() {
            return; // no JSON schema before (a tar or PNG body): nothing a client relied on
        }
        if let (Some(a), Some(b)) = (&old_name, &new_name)
            && !self.seen.insert((a.clone(), b.clone(), side))
        {
            return;
        }
        if new.is_null() {
            self.out.push(format!("{at}: the schema was removed"));
            return;
        }
        self.types(at, old, new, side);
        self.enums(at, old, new, side);
        self.alternatives(at, old, new, side);
        if side == Side::Request {
            self.bounds(at, old, new);
        }
        self.properties(at, old, new, side);
        if let (Some(o), Some(n)) = (old.get("items"), new.get("items")) {
            self.schema(&format!("{at}[]"), o, n, side);
        }
    }

    fn types(&mut self, at: &str, old: &Value, new: &Value, side: Side) {
        let set = |v: &Value| -> BTreeSet<String> {
            match &v["type"] {
                Value::String(t) => [t.clone()].into(),
                Value::Array(ts) => ts
                    .iter()
                    .filter_map(|t| t.as_str().map(String::from))
                    .collect(),
                _ => BTreeSet::new(),
            }
        };
        let (o, n) = (set(old), set(new));
        if o.is_empty() || n.is_empty() {
            return;
        }
        // An integer where a number was is narrower for a request, fine for a response.
        let covers = |wide: &BTreeSet<String>, t: &String| {
            wide.contains(t) || (t == "integer" && wide.contains("number"))
        };
        match side {
            Side::Request => {
                for t in o.iter().filter(|t| !covers(&n, t)) {
                    self.out
                        .push(format!("{at}: type `{t}` is no longer accepted"));
                }
            }
            Side::Response => {
                for t in n.iter().filter(|t| !covers(&o, t)) {
                    self.out
                        .push(format!("{at}: type `{t}` may now be returned"));
                }
            }
        }
    }

    fn enums(&mut self, at: &str, old: &Value, new: &Value, side: Side) {
        let (Some(o), Some(n)) = (old["enum"].as_array(), new["enum"].as_array()) else {
            return;
        };
        let (gone, added) = match side {
            Side::Request => (
                o.iter().filter(|v| !n.contains(v)).collect::<Vec<_>>(),
                "is no longer accepted",
            ),
            Side::Response => (
                n.iter().filter(|v| !o.contains(v)).collect::<Vec<_>>(),
                "may now be returned",
            ),
        };
        for v in gone {
            self.out.push(format!("{at}: value {v} {added}"));
        }
    }

    /// `oneOf` / `anyOf` forms: on a request every old form must still be accepted by some new
    /// one, on a response every new form must be one some old form promised (forms may be
    /// reordered, renamed or moved into components).
    fn alternatives(&mut self, at: &str, old: &Value, new: &Value, side: Side) {
        for key in ["oneOf", "anyOf"] {
            let (Some(o), Some(n)) = (old[key].as_array(), new[key].as_array()) else {
                continue;
            };
            let (each, among) = match side {
                Side::Request => (o, n),
                Side::Response => (n, o),
            };
            for (i, form) in each.iter().enumerate() {
                let trials = among.iter().map(|other| {
                    let (a, b) = match side {
                        Side::Request => (form, other),
                        Side::Response => (other, form),
                    };
                    let mut trial = Compare {
                        old: self.old,
                        new: self.new,
                        out: Vec::new(),
                        seen: self.seen.clone(),
                    };
                    trial.schema(&format!("{at} ({key} {i})"), a, b, side);
                    trial
                });
                match trials.min_by_key(|t| t.out.len()) {
                    Some(best) if best.out.is_empty() => self.seen = best.seen,
                    _ => self.out.push(match side {
                        Side::Request => format!("{at}: form {i} of {key} is no longer accepted"),
                        Side::Response => format!("{at}: form {i} of {key} may now be returned"),
                    }),
                }
            }
        }
    }

    fn bounds(&mut self, at: &str, old: &Value, new: &Value) {
        let tighter = |key: &str, up: bool| -> Option<(f64, f64)> {
            let n = new[key].as_f64()?;
            match old[key].as_f64() {
                None => Some((f64::NAN, n)),
                Some(o) if (up && n > o) || (!up && n < o) => Some((o, n)),
                _ => None,
            }
        };
        for (key, up) in [
            ("minimum", true),
            ("exclusiveMinimum", true),
            ("minItems", true),
            ("minLength", true),
            ("maximum", false),
            ("exclusiveMaximum", false),
            ("maxItems", false),
            ("maxLength", false),
        ] {
            if let Some((o, n)) = tighter(key, up) {
                let was = if o.is_nan() {
                    "none".to_string()
                } else {
                    o.to_string()
                };
                self.out
                    .push(format!("{at}: `{key}` tightened from {was} to {n}"));
            }
        }
    }

    fn properties(&mut self, at: &str, old: &Value, new: &Value, side: Side) {
        let required = |v: &Value| -> BTreeSet<String> {
            v["required"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|r| r.as_str().map(String::from))
                .collect()
        };
        let (old_req, new_req) = (required(old), required(new));
        let empty = serde_json::Map::new();
        let old_props = old["properties"].as_object().unwrap_or(&empty);
        let new_props = new["properties"].as_object().unwrap_or(&empty);
        match side {
            Side::Request => {
                for r in new_req.difference(&old_req) {
                    self.out
                        .push(format!("{at}: property `{r}` is newly required"));
                }
                if new["additionalProperties"] == Value::Bool(false) {
                    for p in old_props.keys().filter(|p| !new_props.contains_key(*p)) {
                        self.out
                            .push(format!("{at}: property `{p}` is no longer accepted"));
                    }
                }
            }
            Side::Response => {
                for r in old_req.iter().filter(|r| !new_req.contains(*r)) {
                    self.out
                        .push(format!("{at}: property `{r}` is no longer always returned"));
                }
            }
        }
        for (name, o) in old_props {
            if let Some(n) = new_props.get(name) {
                self.schema(&format!("{at}.{name}"), o, n, side);
            }
        }
    }
}

/// `"1.2.3"` as numbers.
pub fn semver(version: &str) -> Option<(u64, u64, u64)> {
    let mut parts = version.split('.').map(|p| p.parse::<u64>().ok());
    match (parts.next()??, parts.next()??, parts.next()??, parts.next()) {
        (a, b, c, None) => Some((a, b, c)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// A one-operation document: `request` the body's schema, `response` the 200's.
    fn doc(request: Value, response: Value) -> Value {
        json!({
            "paths": {"/v1/things": {"post": {
                "requestBody": {"content": {"application/json": {"schema": request}}},
                "responses": {"200": {"content": {"application/json": {"schema": response}}}}
            }}},
            "components": {"schemas": {}}
        })
    }

    fn assert_finds(found: &[String], expected: &[&str]) {
        for e in expected {
            assert!(found.iter().any(|f| f.contains(e)), "{e} in {found:?}");
        }
    }

    fn object(props: Value, required: &[&str]) -> Value {
        json!({"type": "object", "additionalProperties": false, "properties": props, "required": required})
    }

    #[test]
    fn an_unchanged_or_widened_contract_breaks_nothing() {
        let before = doc(
            object(
                json!({"runs": {"type": "integer", "minimum": 1, "maximum": 1000}}),
                &[],
            ),
            object(json!({"mean": {"type": "number"}}), &["mean"]),
        );
        assert!(breaking_changes(&before, &before).is_empty());
        let widened = doc(
            object(
                json!({"runs": {"type": "integer", "minimum": 1, "maximum": 100000}, "seed": {"type": "integer"}}),
                &[],
            ),
            object(
                json!({"mean": {"type": "number"}, "std": {"type": "number"}}),
                &["mean", "std"],
            ),
        );
        assert_eq!(breaking_changes(&before, &widened), Vec::<String>::new());
    }

    #[test]
    fn requests_that_accept_less_break_clients() {
        let before = doc(
            json!({"$ref": "#/components/schemas/Req"}),
            json!({"type": "object"}),
        );
        let mut before = before;
        before["components"]["schemas"]["Req"] = object(
            json!({
                "runs": {"type": "integer", "maximum": 1000},
                "format": {"type": "string", "enum": ["qgc_plan", "geojson"]},
                "old": {"type": "string"}
            }),
            &[],
        );
        let mut after = before.clone();
        after["components"]["schemas"]["Req"] = object(
            json!({
                "runs": {"type": "integer", "maximum": 500},
                "format": {"type": "string", "enum": ["qgc_plan"]}
            }),
            &["runs"],
        );
        let found = breaking_changes(&before, &after);
        assert_finds(
            &found,
            &[
                "property `runs` is newly required",
                "property `old` is no longer accepted",
                "value \"geojson\" is no longer accepted",
                "`maximum` tightened from 1000 to 500",
            ],
        );
        assert_eq!(found.len(), 4, "{found:?}");
    }

    #[test]
    fn responses_that_promise_otherwise_break_clients() {
        let before = doc(
            json!({"type": "object"}),
            object(
                json!({"mean": {"type": "number"}, "verdict": {"type": "string", "enum": ["go", "no_go"]}}),
                &["mean", "verdict"],
            ),
        );
        let after = doc(
            json!({"type": "object"}),
            object(
                json!({"mean": {"type": ["number", "null"]}, "verdict": {"type": "string", "enum": ["go", "no_go", "uncertain"]}}),
                &["verdict"],
            ),
        );
        assert_finds(
            &breaking_changes(&before, &after),
            &[
                "property `mean` is no longer always returned",
                "type `null` may now be returned",
                "value \"uncertain\" may now be returned",
            ],
        );
    }

    #[test]
    fn removed_operations_statuses_and_forms_break_clients() {
        let forms = |n: usize| {
            let all = [
                json!({"$ref": "#/components/schemas/A"}),
                json!({"$ref": "#/components/schemas/B"}),
            ];
            json!({"oneOf": all[..n].to_vec()})
        };
        let mut before = doc(forms(2), json!({"type": "object"}));
        before["components"]["schemas"] = json!({
            "A": object(json!({"east_m": {"type": "number"}}), &["east_m"]),
            "B": object(json!({"lat_deg": {"type": "number"}}), &["lat_deg"])
        });
        let mut after = before.clone();
        after["paths"]["/v1/things"]["post"]["requestBody"]["content"]["application/json"]["schema"] =
            forms(1);
        after["paths"]["/v1/things"]["post"]["responses"] = json!({"201": {}});
        after["paths"]["/v1/other"] = json!({});
        let found = breaking_changes(&before, &after);
        assert!(
            found
                .iter()
                .any(|f| f.contains("form 1 of oneOf is no longer accepted")),
            "{found:?}"
        );
        assert!(
            found
                .iter()
                .any(|f| f.contains("the 200 response was removed")),
            "{found:?}"
        );
        let mut gone = before.clone();
        gone["paths"] = json!({});
        assert_eq!(
            breaking_changes(&before, &gone),
            vec!["POST /v1/things: the operation was removed"]
        );
    }

    /// Every media type is compared, not only JSON: a GeoJSON response that may now hold a
    /// geometry type it did not is a break, and so is a media type no longer offered.
    #[test]
    fn other_media_types_are_compared_too() {
        let geo = |types: &[&str]| {
            let mut d = doc(json!({"type": "object"}), json!({"type": "object"}));
            d["paths"]["/v1/things"]["post"]["responses"]["200"]["content"] = json!({
                "application/geo+json": {"schema": object(
                    json!({"type": {"type": "string", "enum": types}}),
                    &["type"],
                )}
            });
            d
        };
        let before = geo(&["Point", "MultiPolygon"]);
        assert!(breaking_changes(&before, &before).is_empty());
        let found = breaking_changes(&before, &geo(&["Point", "LineString", "MultiPolygon"]));
        assert_finds(
            &found,
            &[
                "200 application/geo+json",
                "value \"LineString\" may now be returned",
            ],
        );
        let mut json_only = before.clone();
        json_only["paths"]["/v1/things"]["post"]["responses"]["200"]["content"] =
            json!({"application/json": {"schema": {"type": "object"}}});
        assert_finds(
            &breaking_changes(&before, &json_only),
            &["application/geo+json: the media type is no longer offered"],
        );
    }

    /// Inline forms moved into named components, and reordered, are the same contract.
    #[test]
    fn forms_moved_into_components_break_nothing() {
        let local = object(json!({"east_m": {"type": "number"}}), &["east_m"]);
        let geo = object(json!({"lat_deg": {"type": "number"}}), &["lat_deg"]);
        let before = doc(
            json!({"oneOf": [local, geo]}),
            json!({"oneOf": [{"type": "null"}, local]}),
        );
        let mut after = doc(
            json!({"oneOf": [{"$ref": "#/components/schemas/Geo"}, {"$ref": "#/components/schemas/Local"}]}),
            json!({"oneOf": [{"$ref": "#/components/schemas/Local"}, {"type": "null"}]}),
        );
        after["components"]["schemas"] = json!({"Local": local, "Geo": geo});
        assert_eq!(breaking_changes(&before, &after), Vec::<String>::new());
    }

    #[test]
    fn versions_parse_as_three_numbers() {
        assert_eq!(semver("1.10.2"), Some((1, 10, 2)));
        assert_eq!(semver("1.2"), None);
        assert_eq!(semver("1.2.3.4"), None);
        assert_eq!(semver("v1.2.3"), None);
    }
}
