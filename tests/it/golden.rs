//! The shipped examples' answers, held to committed goldens (`tests/golden/`): a refactoring
//! that changes a number fails here. Wall-clock timings are left out. Integers and strings
//! must match exactly and numbers within [`REL`]: the simulation is plain f64 arithmetic and
//! every TCN kernel (AVX-512, AVX2, portable) gives the same bits, so the answers are the same
//! on every CPU; the margin covers only a C library whose `sin` or `exp` rounds differently.
//!
//! Regenerate after an intended change: `FLIGHTRISK_BLESS=1 cargo test --test it golden::`, then
//! `cargo run -- openapi > openapi/flightrisk.json` (the uniform-wind response is its example).

use crate::common;

use flightrisk::assess::{AssessContext, assess, dto::AssessmentRequest};
use flightrisk::site::SiteCatalog;
use flightrisk::sweep::{SweepRequest, run_sweep};
use serde_json::Value;
use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn context(data: &Path, model: &str) -> AssessContext {
    common::context(
        model,
        SiteCatalog::load(data, &root().join("windfields")).unwrap(),
    )
}

/// Relative tolerance of every number, for every model.
const REL: f64 = 1e-12;

/// A result with every wall-clock measurement taken out, and the model's `runtime` (the
/// kernel set this CPU picked: `native-avx512`, `native-avx2-fma`, ...), which gives the same
/// numbers on each.
fn without_timing(v: &mut Value) {
    match v {
        Value::Object(map) => {
            map.remove("timing");
            if let Some(Value::Object(model)) = map.get_mut("model") {
                model.remove("runtime");
            }
            map.values_mut().for_each(without_timing);
        }
        Value::Array(items) => items.iter_mut().for_each(without_timing),
        _ => {}
    }
}

/// The first place `got` and `want` differ beyond `rel` (numbers) or at all (the rest).
fn difference(got: &Value, want: &Value, rel: f64, at: &str) -> Option<String> {
    match (got, want) {
        (Value::Object(a), Value::Object(b)) => {
            let keys: std::collections::BTreeSet<_> = a.keys().chain(b.keys()).collect();
            keys.into_iter().find_map(|k| {
                let (x, y) = (a.get(k), b.get(k));
                match (x, y) {
                    (Some(x), Some(y)) => difference(x, y, rel, &format!("{at}.{k}")),
                    _ => Some(format!("{at}.{k}: present in only one")),
                }
            })
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => a
            .iter()
            .zip(b)
            .enumerate()
            .find_map(|(i, (x, y))| difference(x, y, rel, &format!("{at}[{i}]"))),
        (Value::Number(a), Value::Number(b)) if a.is_f64() || b.is_f64() => {
            let (x, y) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            let scale = x.abs().max(y.abs()).max(1e-300);
            ((x - y).abs() / scale > rel).then(|| format!("{at}: {x} != {y}"))
        }
        _ if got == want => None,
        _ => Some(format!("{at}: {got} != {want}")),
    }
}

/// Compares `got` with `tests/golden/{name}.json`, or writes it there with FLIGHTRISK_BLESS=1.
fn check(name: &str, got: Value, rel: f64) -> Value {
    let path = root().join("tests/golden").join(format!("{name}.json"));
    check_file(name, &path, got, rel, false)
}

/// [`check`] against any file; `keep_timing` writes the timings too (for documentation files,
/// such as the OpenAPI document's response example), though they are never compared.
fn check_file(name: &str, path: &Path, got: Value, rel: f64, keep_timing: bool) -> Value {
    let mut stripped = got.clone();
    without_timing(&mut stripped);
    if std::env::var("FLIGHTRISK_BLESS").is_ok_and(|v| v == "1") {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let written = if keep_timing { &got } else { &stripped };
        std::fs::write(path, serde_json::to_string_pretty(written).unwrap() + "\n").unwrap();
        return stripped;
    }
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}; bless with FLIGHTRISK_BLESS=1", path.display()));
    let mut want: Value = serde_json::from_str(&text).unwrap();
    without_timing(&mut want);
    if let Some(d) = difference(&stripped, &want, rel, name) {
        panic!("{name} differs from its golden: {d}");
    }
    stripped
}

fn example(name: &str) -> String {
    std::fs::read_to_string(root().join("examples").join(name)).unwrap()
}

fn assess_example(ctx: &AssessContext, name: &str) -> Value {
    let req: AssessmentRequest = serde_json::from_str(&example(name)).unwrap();
    serde_json::to_value(assess(&req, ctx, &|_, _| {}).unwrap()).unwrap()
}

/// Case 1 of the paper on the hawkins map with the s-TCN; the headline Case 1 figures of the
/// README and docs/validation.md (45.24 kJ, CVaR 0.2208) come from this run.
#[test]
fn case1_with_the_s_tcn_matches_its_golden() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let ctx = context(&data, "s-tcn.json");
    let case1 = check(
        "hawkins-case1.s-tcn",
        assess_example(&ctx, "hawkins-case1.json"),
        REL,
    );
    let r = &case1["routes"][0];
    let mean_kj = r["energy_kj"]["mean"].as_f64().unwrap();
    let cvar = r["risk"]["cvar"].as_f64().unwrap();
    assert_eq!(
        format!("{mean_kj:.2} {cvar:.4}"),
        "45.24 0.2208",
        "Case 1 of the README and docs/validation.md"
    );
}

/// The uniform-wind example with the s-TCN (no site: it needs no shared data).
#[test]
fn the_uniform_wind_example_matches_its_golden() {
    let ctx = context(&common::data_path(), "s-tcn.json");
    // Its response is the OpenAPI document's example: it is the golden.
    let response = root().join("examples/uniform-wind.response.json");
    let got = assess_example(&ctx, "uniform-wind.json");
    check_file("uniform-wind", &response, got, REL, true);
}

/// The same Case 1 with the Liu 2017 model.
#[test]
fn case1_with_liu_matches_its_golden() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let ctx = context(&data, "liu.json");
    check(
        "hawkins-case1.liu",
        assess_example(&ctx, "hawkins-case1.json"),
        REL,
    );
}

/// The campus sweep example: BIT* paths, every goal's Monte Carlo, the map and the coverage.
#[test]
fn the_campus_sweep_matches_its_golden() {
    let ctx = context(&common::data_path(), "s-tcn.json");
    let req: SweepRequest = serde_json::from_str(&example("campus-sweep.json")).unwrap();
    let got = serde_json::to_value(run_sweep(&req, &ctx, &|_, _| {}).unwrap()).unwrap();
    check("campus-sweep.s-tcn", got, REL);
}
