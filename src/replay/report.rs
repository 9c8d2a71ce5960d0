//! `flightrisk validate`: the replay protocol end to end, written to `models/VALIDATION.md`.

use super::run::{FlightSet, WindMode};
use super::validate::{Setting, load_cases, replay_all, summarise, winds};
use crate::sim::RunCount;
use crate::vehicle::FlightProfile;
use std::path::{Path, PathBuf};

/// What `flightrisk validate` reads and writes.
#[derive(Debug, Clone)]
pub struct ValidateOptions {
    /// The `m100-energy` folder.
    pub data_dir: PathBuf,
    pub split: crate::train::split::Split,
    /// Energy model manifests to replay with.
    pub models: Vec<PathBuf>,
    /// Runs per flight for the calm and estimated winds (dynamics noise only).
    pub runs: usize,
    /// Runs per flight for the wind distribution with turbulence.
    pub distribution_runs: usize,
    pub seed: u64,
}

/// Replays everything and prints a summary per model, profile, wind and set.
pub fn print_summary(opts: &ValidateOptions) -> anyhow::Result<()> {
    let cases = load_cases(&opts.data_dir, &opts.split)?;
    let winds = winds(&cases);
    if let Ok(path) = std::env::var("FLIGHTRISK_DUMP_ROUTES") {
        let v: Vec<_> = cases.iter().zip(&winds).map(|(c, w)| serde_json::json!({"route": c.route, "wind": w, "sheet_route": c.sheet.route, "t": c.measured_time_s, "e": c.measured_energy_kj})).collect();
        std::fs::write(path, serde_json::to_string(&v)?)?;
    }
    let runs = RunCount::new(opts.runs as u64)?;
    let ok: Vec<u32> = cases.iter().filter(|c| super::validate::reliable(c)).map(|c| c.sheet.flight).collect();
    eprintln!("{} of {} flights reliable", ok.len(), cases.len());
    let settings: Vec<Setting> = FlightProfile::ALL
        .iter()
        .flat_map(|&profile| {
            [WindMode::Calm, WindMode::Estimated].map(|wind| Setting { profile, wind, runs })
        })
        .collect();
    for m in &opts.models {
        let model = crate::energy::load_model(m)?;
        let (res, errs) = replay_all(&cases, &winds, &settings, model.as_ref(), opts.seed);
        for e in &errs {
            eprintln!("{e}");
        }
        for s in &settings {
            for set in [FlightSet::Train, FlightSet::Validation, FlightSet::Test, FlightSet::Random] {
                let g = summarise(res.iter().filter(|r| {
                    r.profile == s.profile && r.wind == s.wind && r.set == set && ok.contains(&r.flight)
                }));
                println!(
                    "{:8} {:14} {:10} {:10} n={:3} energy bias {:+6.2} % MAPE {:5.2} % | time bias {:+6.2} % MAPE {:5.2} %",
                    model.info().name,
                    s.profile.as_str(),
                    s.wind.as_str(),
                    set.as_str(),
                    g.energy.flights,
                    g.energy.bias_percent,
                    g.energy.mape_percent,
                    g.time.bias_percent,
                    g.time.mape_percent
                );
            }
        }
    }
    let _ = Path::new("");
    Ok(())
}
