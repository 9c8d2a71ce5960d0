//! `flightrisk vehicle fit`: a vehicle package fitted from the vehicle's own flights, the way
//! the Matrice 100's shipped files were, in one command: the flight profile
//! (`validate --calibrate`'s fits), the power models (an s-TCN by the training pipeline, the
//! Liu 2017 fit as its baseline), each model's prediction-error spread, and the replay of the
//! held-out flights with all of them (the tables of `models/VALIDATION.md`), named by a
//! `vehicle.json` manifest with the envelope the fitting flights span.
//!
//! Logs are read in the Matrice 100 CSV layout (`flights/<id>.csv` and `flight-sheet.csv`, the
//! sheet giving each flight's commanded route, speed, altitude and payload). Each flight is
//! checked first ([`check_m100`]); a refused one is named with its reason and left out of every
//! set. Nothing is fitted on the test or random-route flights.

use super::log_checks::{Refusal, usable_split};
use super::pipeline;
use super::split::Split;
use super::tcn::{EpochReport, TcnConfig};
use crate::replay::report::{self, ValidateOptions};
use crate::replay::run::ReplayConstants;
use crate::vehicle::registry::VehicleManifest;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// The package's files, in `out_dir`.
pub const PROFILE_FILE: &str = "flight-profile.json";
pub const SPREAD_FILE: &str = "prediction-error.json";
pub const SPLIT_FILE: &str = "split.json";
pub const MANIFEST_FILE: &str = "vehicle.json";
/// The package's energy models: (name in the manifest, manifest file), the default first.
pub const ENERGY_MODELS: [(&str, &str); 2] = [("s-tcn", "s-tcn.json"), ("liu2017", "liu.json")];

/// What `vehicle fit` is asked for.
#[derive(Debug, Clone)]
pub struct FitOptions {
    /// The flights, in the Matrice 100 layout.
    pub logs_dir: PathBuf,
    /// What they are, in the report's and the manifest's words (their source and licence).
    pub data_source: String,
    pub name: String,
    pub title: String,
    /// The package folder (created; files in it are replaced).
    pub out_dir: PathBuf,
    /// The split to fit and hold out by; flights refused by the checks are taken out of it.
    pub split: Split,
    /// The TCN's training settings (its seed included).
    pub tcn: TcnConfig,
    /// Replay runs per flight in calm and estimated wind, and in the wind distribution.
    pub runs: usize,
    pub distribution_runs: usize,
    pub replay_seed: u64,
    /// The command line, recorded in every file written.
    pub command: String,
}

/// What the fit did.
#[derive(Debug)]
pub struct FitOutcome {
    /// Flights left out, (file, why).
    pub refused: Vec<(String, Refusal)>,
    pub manifest: VehicleManifest,
}

/// What a running fit reports, and the flag that stops it.
pub struct FitControl<'a> {
    /// Raised: the fit stops at its next step or TCN epoch with [`Cancelled`].
    pub cancel: &'a AtomicBool,
    /// Each step with the share of the fit done before it (the TCN's epochs run from 0.1 to
    /// 0.6), and each refused flight.
    pub on_step: &'a mut dyn FnMut(f64, &str),
    pub on_epoch: &'a mut dyn FnMut(&EpochReport),
}

impl FitControl<'_> {
    fn step(&mut self, done: f64, what: &str) -> Result<(), Cancelled> {
        if self.cancel.load(Ordering::Relaxed) {
            return Err(Cancelled);
        }
        (self.on_step)(done, what);
        Ok(())
    }
}

/// The fit stopped on its [`FitControl::cancel`] flag; the package folder is incomplete.
#[derive(Debug, thiserror::Error)]
#[error("the vehicle fit was cancelled")]
pub struct Cancelled;

/// Fits the package and writes it to `opts.out_dir`.
pub fn fit(opts: &FitOptions, control: &mut FitControl) -> anyhow::Result<FitOutcome> {
    crate::vehicle::catalog::check_name(&opts.name).map_err(anyhow::Error::msg)?;
    let out = &opts.out_dir;
    std::fs::create_dir_all(out)?;
    let (split, refused) = usable_split(&opts.logs_dir, &opts.split)?;
    for (file, why) in &refused {
        control.step(0.0, &format!("refused {file}: {why}"))?;
    }
    write_json(&out.join(SPLIT_FILE), &split)?;
    // The package's files name each other relative to its folder, so that it can be moved,
    // uploaded and served.
    let split_shown = SPLIT_FILE.to_string();

    control.step(
        0.0,
        "fitting the flight profile on the training and validation flights",
    )?;
    let cases = crate::replay::validate::load_cases(&opts.logs_dir, &split)?;
    let profile = report::fit_profile(&cases, &opts.command)?;
    write_json(&out.join(PROFILE_FILE), &profile)?;

    control.step(
        0.05,
        "fitting the Liu 2017 baseline on the training flights",
    )?;
    let mut liu = super::fit_liu_manifest(&opts.logs_dir, &split)?;
    liu.split_file = split_shown.clone();
    liu.generated_by = opts.command.clone();
    write_json(&out.join(ENERGY_MODELS[1].1), &liu)?;

    control.step(
        0.1,
        "training the s-TCN on the training flights, early-stopped on the validation flights",
    )?;
    let sets = pipeline::load_sets(&opts.logs_dir, &split)?;
    let (cancel, on_epoch) = (control.cancel, &mut *control.on_epoch);
    pipeline::train_and_ship_tcn(
        ENERGY_MODELS[0].0,
        &opts.tcn,
        &sets,
        out,
        &split_shown,
        &opts.command,
        &mut |r| {
            on_epoch(r);
            if cancel.load(Ordering::Relaxed) {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        },
    )?;

    let mut replay = ValidateOptions {
        data_dir: opts.logs_dir.clone(),
        data_source: opts.data_source.clone(),
        split: split.clone(),
        models: ENERGY_MODELS.iter().map(|(_, f)| out.join(f)).collect(),
        runs: opts.runs,
        distribution_runs: opts.distribution_runs,
        seed: opts.replay_seed,
        ideal_anemometer: false,
        constants: ReplayConstants {
            profile: profile.clone(),
            spread: crate::sim::PredictionErrorFit::empty(
                crate::vehicle::FlightProfile::DjiWaypoint,
            ),
        },
        profile_file: PROFILE_FILE.into(),
        spread_file: SPREAD_FILE.into(),
    };
    control.step(
        0.6,
        "fitting each model's prediction error on the profile's flights",
    )?;
    let spread = report::fit_spread(&replay, &cases, &opts.command)?;
    write_json(&out.join(SPREAD_FILE), &spread)?;
    replay.constants.spread = spread;

    control.step(
        0.7,
        "replaying every flight with the fitted profile, models and spread",
    )?;
    report::write_report_on(&replay, cases, out, &opts.command)?;
    append_refusals(&out.join("VALIDATION.md"), &refused)?;
    control.step(0.95, "writing the manifest")?;

    let manifest = super::vehicle_manifest::build(&super::vehicle_manifest::ManifestSpec {
        name: &opts.name,
        title: &opts.title,
        generated_by: opts.command.clone(),
        flights_dir: &opts.logs_dir,
        data: &opts.data_source,
        split: &split,
        split_file: &split_shown,
        files_dir: out,
        files_shown_as: None,
        energy_models: &ENERGY_MODELS,
        airframe: profile.airframe(),
    })?;
    write_json(&out.join(MANIFEST_FILE), &manifest)?;
    Ok(FitOutcome { refused, manifest })
}

/// Names every refused log, and why, at the end of the replay report.
fn append_refusals(report: &Path, refused: &[(String, Refusal)]) -> anyhow::Result<()> {
    use std::fmt::Write;
    let mut md = std::fs::read_to_string(report)?;
    writeln!(md, "\n## Logs refused (left out of every set)\n")?;
    if refused.is_empty() {
        writeln!(md, "None.")?;
    }
    for (file, why) in refused {
        writeln!(md, "- {file}: {why}")?;
    }
    std::fs::write(report, md)?;
    Ok(())
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    std::fs::write(path, serde_json::to_string_pretty(value)? + "\n")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn repo(file: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(file)
    }

    /// The rows of a replay report's results table: (model, profile, wind, set) ->
    /// [flights, energy bias %, energy MAPE %, time bias %, coverage % or NaN].
    fn table(md: &str) -> BTreeMap<[String; 4], [f64; 5]> {
        let num = |c: &str| {
            c.trim_end_matches(" %")
                .trim()
                .parse::<f64>()
                .unwrap_or(f64::NAN)
        };
        md.lines()
            .filter(|l| l.starts_with("| ") && l.matches('|').count() == 11)
            .filter_map(|l| {
                let c: Vec<&str> = l.split('|').map(str::trim).collect();
                let flights = c[5].parse::<f64>().ok()?;
                Some((
                    [c[1], c[2], c[3], c[4]].map(String::from),
                    [flights, num(c[6]), num(c[7]), num(c[8]), num(c[10])],
                ))
            })
            .collect()
    }

    /// The acceptance run: the Matrice 100 fitted from its own training and validation flights
    /// gives back the shipped files (the profile, the Liu fit and the s-TCN to the byte), and its
    /// replay of the held-out flights the shipped report's figures. Replays here fly 2 and 20
    /// runs per flight (the shipped report 8 and 100; `vehicle fit` at its defaults reproduces
    /// the report's tables to the digit), so figures are compared within the Monte Carlo
    /// noise: energy bias and MAPE 0.1 points without the wind distribution and 3 standard
    /// errors with it, coverage 15 points on sets of 20 flights or more, the prediction error's
    /// log sigma 5 %.
    #[test]
    fn the_m100_fitted_from_its_own_flights_gives_back_the_shipped_files_and_figures() {
        let Some(logs_dir) = crate::vehicle_upload::tests::m100_dir() else {
            return;
        };
        // A vehicles folder with the package in it, as `vehicle fit` writes to `vehicles/NAME`.
        let vehicles_dir =
            std::env::temp_dir().join(format!("flightrisk-vehicle-fit-{}", std::process::id()));
        let out_dir = vehicles_dir.join("m100-refit");
        let split: Split =
            serde_json::from_str(&std::fs::read_to_string(repo("models/split.json")).unwrap())
                .unwrap();
        let opts = FitOptions {
            logs_dir,
            data_source: crate::replay::report::M100_FLIGHTS.into(),
            name: "m100-refit".into(),
            title: "Matrice 100, refitted".into(),
            out_dir: out_dir.clone(),
            split,
            tcn: TcnConfig::default(),
            runs: 2,
            distribution_runs: 20,
            replay_seed: 7,
            command: "the vehicle fit test".into(),
        };
        let control = &mut FitControl {
            cancel: &AtomicBool::new(false),
            on_step: &mut |_, _| {},
            on_epoch: &mut |_| {},
        };
        let outcome = fit(&opts, control).unwrap();
        let refused: Vec<&str> = outcome.refused.iter().map(|(f, _)| f.as_str()).collect();
        assert_eq!(refused, ["flights/278.csv"]);
        assert!(matches!(outcome.refused[0].1, Refusal::ClockGap { .. }));

        let read = |file: &str| std::fs::read_to_string(out_dir.join(file)).unwrap();
        let mut profile: crate::vehicle::calibration::M100Calibration =
            serde_json::from_str(&read(PROFILE_FILE)).unwrap();
        profile.generated_by = crate::vehicle::calibration::m100().generated_by.clone();
        assert_eq!(&profile, crate::vehicle::calibration::m100());
        let liu =
            |text: &str| serde_json::from_str::<serde_json::Value>(text).unwrap()["params"].clone();
        assert_eq!(
            liu(&read("liu.json")),
            liu(&std::fs::read_to_string(repo("models/liu.json")).unwrap())
        );
        assert!(
            std::fs::read(out_dir.join("s-tcn.onnx")).unwrap()
                == std::fs::read(repo("models/s-tcn.onnx")).unwrap(),
            "the refitted s-TCN differs from models/s-tcn.onnx"
        );

        let spread: crate::sim::PredictionErrorFit =
            serde_json::from_str(&read(SPREAD_FILE)).unwrap();
        let shipped = crate::sim::committed_prediction_error();
        assert_eq!(spread.fitted_on_flights, shipped.fitted_on_flights);
        for name in ["s-tcn", "liu2017"] {
            let (got, want) = (
                spread.models[name].log_sigma,
                shipped.models[name].log_sigma,
            );
            assert!(
                (got / want - 1.0).abs() < 0.05,
                "{name}: log sigma {got} against {want}"
            );
        }

        let ours = table(&read("VALIDATION.md"));
        let theirs = table(&std::fs::read_to_string(repo("models/VALIDATION.md")).unwrap());
        let mut compared = 0;
        for (key, want) in theirs.iter().filter(|(k, _)| k[0] != "b-tcn") {
            let got = ours.get(key).unwrap_or_else(|| panic!("no row {key:?}"));
            assert_eq!(got[0], want[0], "{key:?}: flights");
            // Calm and estimated runs differ only by the dynamics noise; a distribution run's
            // energy scatters by about 0.8 % about its flight's mean: 3 standard errors of the
            // set's mean at 20 runs.
            let tol = if key[2].starts_with("distribution") {
                2.4 / want[0].sqrt()
            } else {
                0.1
            };
            for i in [1, 2] {
                assert!(
                    (got[i] - want[i]).abs() <= tol,
                    "{key:?}: {got:?} against {want:?}"
                );
            }
            // A p05-p95 of 20 runs is rough: coverage is compared on the larger sets only.
            if want[4].is_finite() && want[0] >= 20.0 {
                assert!(
                    (got[4] - want[4]).abs() <= 15.0,
                    "{key:?}: {got:?} against {want:?}"
                );
            }
            compared += 1;
        }
        assert_eq!(
            compared,
            2 * 24,
            "every s-tcn and liu2017 row of the shipped report"
        );
        assert!(read("VALIDATION.md").contains("- flights/278.csv: clock gap"));

        let builtin = crate::vehicle::registry::m100();
        assert_eq!(outcome.manifest.envelope, builtin.envelope);
        assert_eq!(outcome.manifest.airframe, builtin.airframe);
        let written: VehicleManifest = serde_json::from_str(&read(MANIFEST_FILE)).unwrap();
        assert_eq!(written, outcome.manifest);
        verdict_of_the_package(&vehicles_dir);
        std::fs::remove_dir_all(&vehicles_dir).unwrap();
    }

    /// From logs to a verdict: the package served from its vehicles folder answers a route
    /// naming it with its own model, as the shipped Matrice 100 does (the same s-TCN, profile
    /// and mass physics; a prediction-error spread within 5 %).
    fn verdict_of_the_package(vehicles_dir: &Path) {
        use crate::assess::{AssessContext, Limits, assess, dto::AssessmentRequest};
        let model = crate::energy::load_model(&repo("models/s-tcn.json")).unwrap();
        let mut ctx = AssessContext::new(Default::default(), model.clone(), Limits::default());
        ctx.vehicles =
            std::sync::Arc::new(crate::vehicle::VehicleCatalog::load(vehicles_dir, model).unwrap());
        let ask = |vehicle: &str| {
            let req: AssessmentRequest = serde_json::from_value(serde_json::json!({"routes": [{
                "waypoints": [
                    {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0},
                    {"east_m": 0.0, "north_m": 0.0, "alt_m": 30.0},
                    {"east_m": 600.0, "north_m": 0.0, "alt_m": 30.0},
                    {"east_m": 0.0, "north_m": 0.0, "alt_m": 30.0},
                    {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0}
                ],
                "vehicle": {"name": vehicle},
                "decision": {"risk_limit": 0.9},
                "runs": 40, "seed": 11
            }]}))
            .unwrap();
            assess(&req, &ctx, &|_, _| {}).unwrap().routes.remove(0)
        };
        let (refit, shipped) = (ask("m100-refit"), ask("m100"));
        assert_eq!(refit.model.name, "s-tcn");
        let (a, b) = (
            refit.energy_kj.unwrap().mean,
            shipped.energy_kj.unwrap().mean,
        );
        assert!((a / b - 1.0).abs() < 0.01, "{a} kJ against {b} kJ");
        assert_eq!(
            refit.decision.unwrap().verdict,
            shipped.decision.unwrap().verdict
        );
    }
}
