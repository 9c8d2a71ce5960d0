//! `flightrisk validate`: the replay protocol end to end, written to `models/VALIDATION.md`.

use super::run::{FlightSet, ReplayCase, ReplayConstants, Setting, WindMode};
use super::validate::{load_cases, replay_all, summarise, winds};
use super::wind::WindEstimate;
use crate::sim::RunCount;
use crate::vehicle::FlightProfile;
use std::path::{Path, PathBuf};

/// The shipped flights, as the report names them.
pub const M100_FLIGHTS: &str =
    "the Matrice 100 data set (Rodrigues et al. 2021, doi:10.1184/R1/12683453, CC BY 4.0)";

/// What `flightrisk validate` reads and writes.
#[derive(Debug, Clone)]
pub struct ValidateOptions {
    /// The `m100-energy` folder.
    pub data_dir: PathBuf,
    /// What the flights are, in the report's words ([`M100_FLIGHTS`] for the shipped data).
    pub data_source: String,
    pub split: crate::train::split::Split,
    /// Energy model manifests to replay with.
    pub models: Vec<PathBuf>,
    /// Runs per flight for the calm and estimated winds (dynamics noise only).
    pub runs: usize,
    /// Runs per flight for the wind distribution with turbulence.
    pub distribution_runs: usize,
    pub seed: u64,
    /// Feed the models the true air-relative velocity instead of the profile's anemometer.
    pub ideal_anemometer: bool,
    /// The flight profile and prediction error replayed with.
    pub constants: ReplayConstants,
    /// Where the report says `constants`' profile and spread are kept
    /// (`models/flight-profile.json` and `models/prediction-error.json` for the committed ones).
    pub profile_file: String,
    pub spread_file: String,
}

impl ValidateOptions {
    /// A replay setting at these options' run counts (`distribution_runs` for the wind
    /// distribution, `runs` otherwise) and anemometer.
    fn setting(
        &self,
        profile: FlightProfile,
        wind: WindMode,
        prediction_error: bool,
    ) -> anyhow::Result<Setting> {
        let runs = match wind {
            WindMode::Distribution => self.distribution_runs,
            WindMode::Calm | WindMode::Estimated => self.runs,
        };
        Ok(Setting {
            profile,
            wind,
            runs: RunCount::new(runs as u64)?,
            prediction_error,
            ideal_anemometer: self.ideal_anemometer,
        })
    }
}

/// Fits the flight profile on the reliable training and validation flights of the triangle and
/// writes it to `out` (`models/flight-profile.json`; rebuild to use it).
pub fn write_calibration(opts: &ValidateOptions, out: &Path) -> anyhow::Result<()> {
    let cases = load_cases(&opts.data_dir, &opts.split)?;
    let cal = fit_profile(&cases, "flightrisk validate --calibrate")?;
    std::fs::write(out, serde_json::to_string_pretty(&cal)? + "\n")?;
    eprintln!(
        "fitted on {} flights -> {} (rebuild to use it)",
        cal.fitted_on_flights.len(),
        out.display()
    );
    Ok(())
}

/// The flight profile fitted on the reliable training and validation flights of the triangle
/// among `cases`; `generated_by` is the command recorded in it.
pub fn fit_profile(
    cases: &[ReplayCase],
    generated_by: &str,
) -> anyhow::Result<crate::vehicle::calibration::M100Calibration> {
    let fit: Vec<_> = cases.iter().filter(|c| fitting_case(c)).collect();
    Ok(super::calibrate::calibrate(&fit, generated_by)?)
}

/// Fits the prediction error of each model on the same flights as the profile and writes it to
/// `out` (`models/prediction-error.json`; rebuild to use it).
pub fn write_spread_calibration(opts: &ValidateOptions, out: &Path) -> anyhow::Result<()> {
    let on_disk: crate::vehicle::calibration::M100Calibration = serde_json::from_str(
        &std::fs::read_to_string(crate::vehicle::calibration::CALIBRATION_FILE)?,
    )?;
    anyhow::ensure!(
        &on_disk == crate::vehicle::calibration::m100() && on_disk == opts.constants.profile,
        "{} differs from the compiled-in profile: rebuild before fitting the spread",
        crate::vehicle::calibration::CALIBRATION_FILE
    );
    let cases = load_cases(&opts.data_dir, &opts.split)?;
    let doc = fit_spread(opts, &cases, "flightrisk validate --calibrate-spread")?;
    std::fs::write(out, serde_json::to_string_pretty(&doc)? + "\n")?;
    eprintln!(
        "fitted on {} flights -> {} (rebuild to use it)",
        doc.fitted_on_flights.len(),
        out.display()
    );
    Ok(())
}

/// The prediction error of each of `opts.models` on the flights the profile is fitted on, with
/// `opts.constants`' profile. Each flight is replayed with the dji_waypoint profile in its
/// estimated wind (the residual) and in its wind distribution without the prediction error
/// (what the simulation already spreads).
pub fn fit_spread(
    opts: &ValidateOptions,
    cases: &[ReplayCase],
    generated_by: &str,
) -> anyhow::Result<crate::sim::PredictionErrorFit> {
    let k = &opts.constants;
    let (fit, fit_winds): (Vec<&ReplayCase>, Vec<Option<WindEstimate>>) = cases
        .iter()
        .zip(winds(cases, &k.profile.anemometer))
        .filter(|(c, _)| fitting_case(c))
        .unzip();
    let profile = FlightProfile::DjiWaypoint;
    let settings = [
        opts.setting(profile, WindMode::Estimated, false)?,
        opts.setting(profile, WindMode::Distribution, false)?,
    ];
    let mut models = std::collections::BTreeMap::new();
    for m in &opts.models {
        let model = crate::energy::load_model(m)?;
        let (res, errs) = replay_all(&fit, &fit_winds, &settings, model.as_ref(), k, opts.seed);
        anyhow::ensure!(errs.is_empty(), "replays failed: {errs:?}");
        let of = |w: WindMode| res.iter().filter(move |r| r.wind == w);
        let residuals: Vec<f64> = of(WindMode::Estimated)
            .map(|r| (r.measured_energy_kj / r.energy_kj).ln())
            .collect();
        // p05..p95 spans 2 x 1.645 standard deviations of a normal.
        let simulated: Vec<f64> = of(WindMode::Distribution)
            .map(|r| (r.energy_p95_kj / r.energy_p05_kj).ln() / (2.0 * 1.6449))
            .collect();
        let spread = crate::sim::ModelSpread::from_residuals(&residuals, &simulated);
        eprintln!("{}: {spread:?}", model.info().name);
        models.insert(model.info().name.clone(), spread);
    }
    Ok(crate::sim::PredictionErrorFit {
        generated_by: generated_by.into(),
        profile,
        fitted_on_flights: fit.iter().map(|c| c.sheet.flight).collect(),
        models,
    })
}

/// The flights constants are fitted on: reliable triangles of the training and validation sets.
fn fitting_case(c: &ReplayCase) -> bool {
    c.set.for_fitting()
        && c.sheet.route == super::validate::TRIANGLE_ROUTE
        && super::validate::reliable(c)
}

/// A table row of the report.
struct Row {
    model: String,
    setting: Setting,
    set: FlightSet,
    summary: super::validate::GroupSummary,
}

const SETS: [FlightSet; 4] = [
    FlightSet::Train,
    FlightSet::Validation,
    FlightSet::Test,
    FlightSet::Random,
];

/// Both profiles in calm and estimated wind at `opts.runs`, and with `distribution` the
/// dji_waypoint profile in the wind distribution at `opts.distribution_runs`.
fn settings(opts: &ValidateOptions, distribution: bool) -> anyhow::Result<Vec<Setting>> {
    let mut settings = Vec::new();
    for profile in FlightProfile::ALL {
        for wind in [WindMode::Calm, WindMode::Estimated] {
            settings.push(opts.setting(profile, wind, false)?);
        }
    }
    if distribution {
        // The simulation's own spread, then the full predictive distribution.
        for prediction_error in [false, true] {
            settings.push(opts.setting(
                FlightProfile::DjiWaypoint,
                WindMode::Distribution,
                prediction_error,
            )?);
        }
    }
    Ok(settings)
}

/// Every flight, which of them were replayed, and the results.
struct Evaluation {
    cases: Vec<ReplayCase>,
    winds: Vec<Option<WindEstimate>>,
    reliable: Vec<bool>,
    rows: Vec<Row>,
    /// Energy errors of each model on the recorded features, by set.
    recorded: Vec<(String, FlightSet, super::validate::ErrorStats)>,
    /// The first model's test errors by condition (markdown).
    breakdown: String,
    /// The test flight of median absolute energy error (first model, dji_waypoint, estimated
    /// wind), and that error.
    typical: Option<(u32, f64)>,
    /// The first model, which `typical` was chosen with (and is plotted with).
    first_model: Option<std::sync::Arc<dyn crate::energy::EnergyModel>>,
}

/// Replays every reliable flight of `cases` with every model in every setting.
fn evaluate(
    opts: &ValidateOptions,
    cases: Vec<ReplayCase>,
    settings: &[Setting],
) -> anyhow::Result<Evaluation> {
    let constants = &opts.constants;
    let winds = winds(&cases, &constants.profile.anemometer);
    let reliable: Vec<bool> = cases.iter().map(super::validate::reliable).collect();
    let (kept, kept_winds): (Vec<&ReplayCase>, Vec<Option<WindEstimate>>) = cases
        .iter()
        .zip(&winds)
        .zip(&reliable)
        .filter(|(_, ok)| **ok)
        .map(|((c, w), _)| (c, *w))
        .unzip();
    let (mut rows, mut recorded, mut breakdown) = (Vec::new(), Vec::new(), String::new());
    let (mut typical, mut first_model) = (None, None);
    for (k, m) in opts.models.iter().enumerate() {
        let model = crate::energy::load_model(m)?;
        let name = model.info().name.clone();
        let (res, errs) = replay_all(
            &kept,
            &kept_winds,
            settings,
            model.as_ref(),
            constants,
            opts.seed,
        );
        for e in &errs {
            tracing::warn!("{e}");
        }
        for s in settings {
            for set in SETS {
                rows.push(Row {
                    model: name.clone(),
                    setting: *s,
                    set,
                    summary: summarise(res.iter().filter(|r| {
                        r.profile == s.profile
                            && r.wind == s.wind
                            && r.prediction_error == s.prediction_error
                            && r.set == set
                    })),
                });
            }
        }
        let rec = super::validate::recorded_errors(&kept, model.as_ref());
        for set in SETS {
            let e = super::validate::ErrorStats::of(
                kept.iter()
                    .zip(&rec)
                    .filter(|(c, _)| c.set == set)
                    .filter_map(|(_, e)| *e),
            );
            recorded.push((name.clone(), set, e));
        }
        if k == 0 {
            breakdown = breakdown_tables(&kept, &res);
            typical = typical_test_flight(&res);
            first_model = Some(model.clone());
        }
    }
    Ok(Evaluation {
        cases,
        winds,
        reliable,
        rows,
        recorded,
        breakdown,
        typical,
        first_model,
    })
}

/// The test flight whose absolute energy error (dji_waypoint, estimated wind) is the median.
fn typical_test_flight(res: &[super::run::ReplayResult]) -> Option<(u32, f64)> {
    let mut test: Vec<(u32, f64)> = res
        .iter()
        .filter(|r| {
            r.set == FlightSet::Test
                && r.profile == FlightProfile::DjiWaypoint
                && r.wind == WindMode::Estimated
        })
        .map(|r| (r.flight, r.energy_error()))
        .collect();
    test.sort_by(|a, b| a.1.abs().total_cmp(&b.1.abs()));
    test.get(test.len() / 2).copied()
}

/// Writes the two figures into `out_dir` and returns their markdown section.
fn write_figures(
    opts: &ValidateOptions,
    ev: &Evaluation,
    out_dir: &Path,
) -> anyhow::Result<String> {
    use std::fmt::Write;
    crate::plotting::use_font(None)?;
    let mut md = String::from("## Figures\n\n");
    if let (Some((id, err)), Some(model)) = (ev.typical, &ev.first_model) {
        let i = ev
            .cases
            .iter()
            .position(|c| c.sheet.flight == id)
            .expect("a replayed flight");
        let (case, wind) = (&ev.cases[i], ev.winds[i].as_ref());
        let setting = opts.setting(FlightProfile::DjiWaypoint, WindMode::Estimated, false)?;
        let seed = opts.seed.wrapping_add(id as u64);
        let k = &opts.constants;
        let (t, p) = super::run::simulated_power(case, setting, wind, model.as_ref(), k, seed)?;
        let f = &case.log.flight;
        let title = format!(
            "flight {id} (test): {} m/s, {} m, {} kg; {} on one simulated run",
            case.sheet.speed_mps,
            case.sheet.altitude_m,
            case.sheet.payload_kg,
            model.info().name
        );
        super::plots::plot_flight(
            &out_dir.join(TYPICAL_FLIGHT_PNG),
            &title,
            (&f.time_s, &f.power_w),
            (&t, &p),
        )?;
        writeln!(
            md,
            "A typical test flight, {id} (median absolute energy error of the test flights, \
{:+.1} % over its runs; dji_waypoint, estimated wind), measured against one simulated run:\n\n\
![flight {id}]({TYPICAL_FLIGHT_PNG})\n",
            100.0 * err
        )?;
    }
    let routes: Vec<&super::reconstruct::ReconstructedRoute> = ev
        .cases
        .iter()
        .zip(&ev.reliable)
        .filter(|(c, ok)| **ok && c.sheet.route == super::validate::TRIANGLE_ROUTE)
        .map(|(c, _)| &c.route)
        .collect();
    super::plots::plot_routes(
        &out_dir.join(ROUTE_MAP_PNG),
        &format!(
            "route 5 as recovered from {} flights (ENU, take-off at 0)",
            routes.len()
        ),
        &routes,
    )?;
    writeln!(
        md,
        "Route 5 as recovered from each replayed flight, each from its own headings and leg times (legs 0 and 2 move with the take-off spot; the leg directions scatter between flights by several degrees):\n\n![route 5]({ROUTE_MAP_PNG})\n"
    )?;
    Ok(md)
}

/// How the p05-p95 interval is made and what the spread replayed with holds (markdown).
fn coverage_section(opts: &ValidateOptions) -> String {
    use std::fmt::Write;
    let fit = &opts.constants.spread;
    let mut md = format!(
        "\n## Interval coverage\n\nThe wind estimate's uncertainty and Dryden turbulence alone \
(rows *distribution, wind only*) spread the simulated energy by about its *simulated spread RMS* \
below (log standard deviation), far less than the real flights scatter. What they scatter beyond \
it (the energy model, the battery, the day) is a per-run lognormal factor of mean 1 on the energy, \
fitted per model by `{}` on the same training and validation \
flights as the profile: `log_sigma = sqrt(residual_rms^2 - wind_spread_rms^2)`, the residual \
being ln(measured / predicted) in the estimated wind (`{}`). Rows \
*distribution* carry it, as the service does for every dji_waypoint assessment (reported as \
`model.prediction_error_log_sigma`).\n\n\
| model | log_sigma | residual RMS | simulated spread RMS | flights |\n|---|---|---|---|---|\n",
        fit.generated_by, opts.spread_file
    );
    for (name, m) in &fit.models {
        let _ = writeln!(
            md,
            "| {name} | {:.4} | {:.4} | {:.4} | {} |",
            m.log_sigma, m.residual_rms, m.wind_spread_rms, m.flights
        );
    }
    md
}

const TYPICAL_FLIGHT_PNG: &str = "validation-typical-test-flight.png";
const ROUTE_MAP_PNG: &str = "validation-route-5.png";

/// The results table (markdown).
fn rows_table(rows: &[Row]) -> String {
    use std::fmt::Write;
    let mut md = String::from(
        "| model | profile | wind | set | flights | energy bias | energy MAPE | time bias | time MAPE | p05-p95 coverage |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    // A vehicle's own logs have no random-route flights: a set without flights has no row.
    for r in rows.iter().filter(|r| r.summary.energy.flights > 0) {
        let cov = if r.setting.wind == WindMode::Distribution {
            format!("{:.0} %", r.summary.coverage_percent)
        } else {
            "-".into()
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {:+.2} % | {:.2} % | {:+.2} % | {:.2} % | {} |",
            r.model,
            r.setting.profile.as_str(),
            if r.setting.wind == WindMode::Distribution && !r.setting.prediction_error {
                "distribution, wind only"
            } else {
                r.setting.wind.as_str()
            },
            r.set.as_str(),
            r.summary.energy.flights,
            r.summary.energy.bias_percent,
            r.summary.energy.mape_percent,
            r.summary.time.bias_percent,
            r.summary.time.mape_percent,
            cov
        );
    }
    md
}

/// Replays every reliable flight with every model and setting and writes `VALIDATION.md` and
/// `replay-routes.json` into `out_dir`.
pub fn write_report(opts: &ValidateOptions, out_dir: &Path, command: &str) -> anyhow::Result<()> {
    write_report_on(
        opts,
        load_cases(&opts.data_dir, &opts.split)?,
        out_dir,
        command,
    )
}

/// [`write_report`] on cases already loaded.
pub fn write_report_on(
    opts: &ValidateOptions,
    cases: Vec<ReplayCase>,
    out_dir: &Path,
    command: &str,
) -> anyhow::Result<()> {
    use std::fmt::Write;
    let ev = evaluate(opts, cases, &settings(opts, true)?)?;
    write_routes(
        &out_dir.join("replay-routes.json"),
        &ev.cases,
        &ev.winds,
        &ev.reliable,
    )?;
    let triangle = |c: &&ReplayCase| c.sheet.route == super::validate::TRIANGLE_ROUTE;
    let replayed = || ev.cases.iter().zip(&ev.reliable).filter(|(_, ok)| **ok);
    let mut md = String::new();
    writeln!(
        md,
        "# Replay of the real flights: predicted against measured energy and time\n"
    )?;
    writeln!(
        md,
        "Written by `{command}`. Every flight of {} is flown again by the engine: its route \
recovered from its own \
rows (`src/replay/reconstruct.rs`: legs from the nose heading and the anemometer, lengths = \
commanded ground speed x time between the half-level crossings), its commanded speed, payload \
and air density, and its wind either calm or estimated from its anemometer against the \
commanded ground velocity (`src/replay/wind.rs`). The flight profile's constants \
(`{}`) were fitted by `{}` on the training \
and validation flights only; **test** and **random** rows are held out. Train and validation \
rows are fits, not validations.\n",
        opts.data_source, opts.profile_file, opts.constants.profile.generated_by
    )?;
    writeln!(
        md,
        "Flights: {} with a CSV and a set; {} replayed (route recovered reliably), {} of the {} \
triangle (route 5) flights. Runs per flight: {} (calm, estimated: dynamics noise only), {} \
(distribution: the wind estimate and its standard error as the run-to-run distribution, \
Dryden turbulence on, and each run's energy scaled by the model's fitted prediction error, as \
the service answers; see *Interval coverage*). Routes and wind estimates: \
`{}`.\n",
        ev.cases.len(),
        replayed().count(),
        replayed().filter(|(c, _)| triangle(c)).count(),
        ev.cases.iter().filter(triangle).count(),
        opts.runs,
        opts.distribution_runs,
        Path::new(&opts.profile_file)
            .with_file_name("replay-routes.json")
            .display()
    )?;
    writeln!(md, "## Energy and flight time, by set\n")?;
    writeln!(
        md,
        "Bias = mean relative error (predicted / measured - 1); MAPE = mean absolute relative error; coverage = share of flights whose measured energy is inside the predicted p05-p95.\n"
    )?;
    md.push_str(&rows_table(&ev.rows));
    md.push_str(&coverage_section(opts));
    writeln!(
        md,
        "\n## The energy model alone (recorded features, no simulation)\n"
    )?;
    writeln!(
        md,
        "| model | set | flights | energy bias | energy MAPE |\n|---|---|---|---|---|"
    )?;
    for (name, set, e) in ev.recorded.iter().filter(|(_, _, e)| e.flights > 0) {
        writeln!(
            md,
            "| {name} | {} | {} | {:+.2} % | {:.2} % |",
            set.as_str(),
            e.flights,
            e.bias_percent,
            e.mape_percent
        )?;
    }
    writeln!(md, "\n{}", ev.breakdown)?;
    md.push_str(&write_figures(opts, &ev, out_dir)?);
    writeln!(md, "## Flights not replayed\n")?;
    for (c, ok) in ev.cases.iter().zip(&ev.reliable) {
        if !ok {
            let why = if c.route.problems.is_empty() {
                format!(
                    "{} legs, closure {:.0} m",
                    c.route.legs.len(),
                    c.route.closure_m()
                )
            } else {
                c.route.problems.join("; ")
            };
            writeln!(
                md,
                "- {} ({}, route {}): {why}",
                c.sheet.flight,
                c.set.as_str(),
                c.sheet.route
            )?;
        }
    }
    std::fs::write(out_dir.join("VALIDATION.md"), md)?;
    Ok(())
}

/// Errors of the first model's dji_waypoint replays in estimated wind on the test flights, by
/// commanded speed, altitude and payload.
fn breakdown_tables(cases: &[&ReplayCase], res: &[super::run::ReplayResult]) -> String {
    use std::fmt::Write;
    let mut md = String::new();
    let test: Vec<_> = res
        .iter()
        .filter(|r| {
            r.set == FlightSet::Test
                && r.profile == FlightProfile::DjiWaypoint
                && r.wind == WindMode::Estimated
        })
        .collect();
    let sheet = |id: u32| {
        &cases
            .iter()
            .find(|c| c.sheet.flight == id)
            .expect("replayed")
            .sheet
    };
    type Key = fn(&crate::train::data::SheetEntry) -> f64;
    let keys: [(&str, Key); 3] = [
        ("speed (m/s)", |s| s.speed_mps),
        ("altitude (m)", |s| s.altitude_m),
        ("payload (kg)", |s| s.payload_kg),
    ];
    let _ = writeln!(
        md,
        "## Test flights by condition ({}, dji_waypoint, estimated wind)\n",
        test.first().map_or("", |r| r.model.as_str())
    );
    for (label, key) in keys {
        let mut values: Vec<f64> = test.iter().map(|r| key(sheet(r.flight))).collect();
        values.sort_by(f64::total_cmp);
        values.dedup();
        let _ = writeln!(
            md,
            "| {label} | flights | energy bias | energy MAPE | time bias | time MAPE |\n|---|---|---|---|---|---|"
        );
        for v in values {
            let g = summarise(test.iter().copied().filter(|r| key(sheet(r.flight)) == v));
            let _ = writeln!(
                md,
                "| {v} | {} | {:+.2} % | {:.2} % | {:+.2} % | {:.2} % |",
                g.energy.flights,
                g.energy.bias_percent,
                g.energy.mape_percent,
                g.time.bias_percent,
                g.time.mape_percent
            );
        }
        let _ = writeln!(md);
    }
    md
}

/// The recovered routes and wind estimates, one object per flight.
fn write_routes(
    path: &Path,
    cases: &[ReplayCase],
    winds: &[Option<WindEstimate>],
    reliable: &[bool],
) -> anyhow::Result<()> {
    let v: Vec<_> = cases
        .iter()
        .zip(winds)
        .zip(reliable)
        .map(|((c, w), ok)| {
            serde_json::json!({
                "flight": c.sheet.flight,
                "set": c.set,
                "sheet_route": c.sheet.route,
                "speed_mps": c.sheet.speed_mps,
                "altitude_m": c.sheet.altitude_m,
                "payload_kg": c.sheet.payload_kg,
                "reliable": ok,
                "measured_energy_kj": c.measured_energy_kj,
                "measured_time_s": c.measured_time_s,
                "route": c.route,
                "wind": w,
            })
        })
        .collect();
    let doc = serde_json::json!({
        "method": "src/replay/reconstruct.rs (legs) and src/replay/wind.rs (wind); written by flightrisk validate",
        "flights": v,
    });
    std::fs::write(path, serde_json::to_string_pretty(&doc)? + "\n")?;
    Ok(())
}

/// Replays the reliable flights in calm and estimated wind and prints the results table.
pub fn print_summary(opts: &ValidateOptions) -> anyhow::Result<()> {
    let cases = load_cases(&opts.data_dir, &opts.split)?;
    let ev = evaluate(opts, cases, &settings(opts, false)?)?;
    eprintln!(
        "{} of {} flights replayed",
        ev.reliable.iter().filter(|ok| **ok).count(),
        ev.cases.len()
    );
    print!("{}", rows_table(&ev.rows));
    Ok(())
}
