//! One command that trains and evaluates every model on the fixed split and writes the shipped
//! artefacts: `models/<name>.onnx` + `.json`, `models/per-flight.csv`, `models/REPORT.md`.

use super::data::{self, Flight};
use super::metrics::{
    MIN_SECTION_STEPS, PELT_PENALTY, mape_percent, pelt_l2, section_energy_error_percent,
    total_energy_error_percent,
};
use super::resample::{resample, unwrap};
use super::split::Split;
use super::tcn::{EpochReport, TcnConfig, train_tcn};
use crate::energy::tcn::{OnnxEnergyModel, Runtime, TcnManifest, TcnWeights, export_onnx};
use crate::energy::{EnergyModel, FeatureSequence, ModelInfo};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// Sample period of the resampled data and of the simulator, s.
pub const SAMPLE_PERIOD_S: f64 = 0.1;

/// The sets of the split, loaded and resampled.
pub struct Sets {
    pub sets: Vec<(&'static str, Vec<Flight>)>,
    pub data_sha256: String,
}

impl Sets {
    /// Every flight's anemometer readings turned back into the true air-relative velocity
    /// through `sensor` ([`crate::vehicle::AnemometerModel::true_flow`]): inputs a simulator can
    /// produce without a sensor model (the alternative measured in `models/VALIDATION.md`).
    pub fn with_true_airspeed(mut self, sensor: &crate::vehicle::AnemometerModel) -> Self {
        for (_, flights) in &mut self.sets {
            for f in flights {
                for r in &mut f.rows {
                    let (speed, x, y) = sensor.true_flow(
                        r.airspeed_mps as f64,
                        r.airspeed_x_mps as f64,
                        r.airspeed_y_mps as f64,
                    );
                    r.airspeed_mps = speed as f32;
                    r.airspeed_x_mps = x as f32;
                    r.airspeed_y_mps = y as f32;
                }
            }
        }
        self
    }

    pub fn get(&self, name: &str) -> Vec<&Flight> {
        self.sets
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, f)| f.iter().collect())
            .unwrap_or_default()
    }
}

/// Loads every flight of the split and resamples it to [`SAMPLE_PERIOD_S`].
pub fn load_sets(flights_dir: &Path, split: &Split) -> Result<Sets, data::DataError> {
    let mut hasher = Sha256::new();
    let mut ids: Vec<u32> = [
        &split.train[..],
        &split.validation,
        &split.test,
        &split.random,
    ]
    .concat();
    ids.sort_unstable();
    for id in &ids {
        let path = flights_dir.join("flights").join(format!("{id}.csv"));
        let bytes = std::fs::read(&path).map_err(|e| data::DataError::Read {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        hasher.update(&bytes);
    }
    let load = |ids: &[u32]| -> Result<Vec<Flight>, data::DataError> {
        ids.iter()
            .map(|&i| {
                Ok(resample(
                    &data::load_flight(flights_dir, i)?,
                    SAMPLE_PERIOD_S,
                ))
            })
            .collect()
    };
    Ok(Sets {
        sets: vec![
            ("train", load(&split.train)?),
            ("validation", load(&split.validation)?),
            ("test", load(&split.test)?),
            ("random", load(&split.random)?),
        ],
        data_sha256: hex::encode(hasher.finalize()),
    })
}

/// Metrics of one flight.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlightMetrics {
    pub mape_percent: f64,
    pub re_percent: f64,
    pub energy_error_percent: f64,
}

/// Per-flight metrics of predicted power against the measurement.
pub fn flight_metrics(f: &Flight, predicted_w: &[f64]) -> FlightMetrics {
    let bounds = pelt_l2(&unwrap(&f.theta_rad), PELT_PENALTY, MIN_SECTION_STEPS);
    FlightMetrics {
        mape_percent: mape_percent(predicted_w, &f.power_w),
        re_percent: section_energy_error_percent(predicted_w, &f.power_w, &bounds, SAMPLE_PERIOD_S),
        energy_error_percent: total_energy_error_percent(predicted_w, &f.power_w, SAMPLE_PERIOD_S),
    }
}

/// Evaluation of one model on every set.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Evaluation {
    pub model: String,
    pub parameters: usize,
    /// Per set: per flight (id, metrics).
    pub per_flight: Vec<(String, Vec<(u32, FlightMetrics)>)>,
}

impl Evaluation {
    /// Mean metrics per set: {set: {mape, re, energy}}; a set without flights (a vehicle's own
    /// logs have no random-route flights) has none.
    pub fn means(&self) -> BTreeMap<String, BTreeMap<String, f64>> {
        self.per_flight
            .iter()
            .filter(|(_, rows)| !rows.is_empty())
            .map(|(set, rows)| {
                let n = rows.len() as f64;
                let mean =
                    |f: fn(&FlightMetrics) -> f64| rows.iter().map(|(_, m)| f(m)).sum::<f64>() / n;
                let m: BTreeMap<String, f64> = [
                    ("mape_percent".to_string(), mean(|m| m.mape_percent)),
                    ("re_percent".to_string(), mean(|m| m.re_percent)),
                    (
                        "energy_error_percent".to_string(),
                        mean(|m| m.energy_error_percent),
                    ),
                ]
                .into_iter()
                .collect();
                (set.to_string(), m)
            })
            .collect()
    }
}

/// Evaluates a power predictor on every set.
pub fn evaluate(
    model: &str,
    parameters: usize,
    sets: &Sets,
    predict: &dyn Fn(&Flight) -> Vec<f64>,
) -> Evaluation {
    Evaluation {
        model: model.into(),
        parameters,
        per_flight: sets
            .sets
            .iter()
            .map(|(name, flights)| {
                (
                    name.to_string(),
                    flights
                        .iter()
                        .map(|f| (f.id, flight_metrics(f, &predict(f))))
                        .collect(),
                )
            })
            .collect(),
    }
}

fn sequence(f: &Flight) -> FeatureSequence {
    FeatureSequence {
        rows: f.rows.clone(),
        density_kgpm3: f.density_kgpm3 as f32,
        payload_kg: f.payload_kg as f32,
    }
}

/// Input ranges over the training flights, per feature.
fn input_ranges(train: &[&Flight]) -> BTreeMap<String, [f32; 2]> {
    let mut r: BTreeMap<String, [f32; 2]> = BTreeMap::new();
    let mut put = |k: &str, v: f32| {
        let e = r
            .entry(k.to_string())
            .or_insert([f32::INFINITY, f32::NEG_INFINITY]);
        e[0] = e[0].min(v);
        e[1] = e[1].max(v);
    };
    for f in train {
        for row in &f.rows {
            put("airspeed", row.airspeed_mps);
            put("airspeed_x", row.airspeed_x_mps);
            put("airspeed_y", row.airspeed_y_mps);
            put("vertspd", row.vertspd_mps);
            put("aoa", row.aoa_rad);
        }
        put("density", f.density_kgpm3 as f32);
        put("payload", f.payload_kg as f32);
    }
    r
}

/// Trains one TCN, exports and verifies its ONNX file, writes its manifest (recording
/// `generated_by`), and evaluates it.
pub fn train_and_ship_tcn(
    name: &str,
    cfg: &TcnConfig,
    sets: &Sets,
    models_dir: &Path,
    split_file: &str,
    generated_by: &str,
    progress: &mut dyn FnMut(&EpochReport) -> std::ops::ControlFlow<()>,
) -> anyhow::Result<Evaluation> {
    let (train, validation) = (sets.get("train"), sets.get("validation"));
    let (net, epochs) = train_tcn(cfg, &train, &validation, progress)?;
    let weights: TcnWeights = net.weights()?;
    let onnx = export_onnx(
        &weights,
        &format!("flightrisk {name}: power_w [N, T] from time_varying [N, T, 5] and static [N, 2]"),
    );
    let onnx_file = format!("{name}.onnx");
    std::fs::write(models_dir.join(&onnx_file), &onnx)?;
    let info = ModelInfo {
        name: name.into(),
        version: "1".into(),
        sample_period_s: SAMPLE_PERIOD_S,
        flops_per_step: None,
        runtime: String::new(),
    };
    let runtime = OnnxEnergyModel::from_onnx_bytes_with(&onnx, info, Runtime::Tract)?;
    verify_export(&runtime, &net, &validation)?;
    let eval = evaluate(name, weights.parameter_count(), sets, &|f| {
        net.predict_flight_w(f).expect("forward")
    });
    let (tv, st) = TcnManifest::feature_specs();
    let manifest = TcnManifest {
        name: name.into(),
        version: "1".into(),
        onnx_file,
        architecture: format!(
            "TCN, {} filters, kernel 2, dilations {:?}, dense {} (receptive field {} steps)",
            cfg.filters,
            cfg.dilations,
            cfg.hidden,
            weights.receptive_field_steps()
        ),
        parameters: weights.parameter_count(),
        time_varying_features: tv,
        static_features: st,
        output: crate::energy::tcn::FeatureSpec {
            name: "power_w".into(),
            unit: "W".into(),
        },
        sample_period_s: SAMPLE_PERIOD_S,
        receptive_field_steps: weights.receptive_field_steps(),
        input_ranges: input_ranges(&train),
        split_file: split_file.into(),
        data_sha256: sets.data_sha256.clone(),
        seed: cfg.seed,
        epochs_trained: epochs,
        metrics: eval.means(),
        generated_by: generated_by.into(),
    };
    std::fs::write(
        models_dir.join(format!("{name}.json")),
        serde_json::to_string_pretty(&manifest)? + "\n",
    )?;
    Ok(eval)
}

/// The exported graph run by tract must match candle's forward pass within 1e-4 relative.
fn verify_export(
    runtime: &OnnxEnergyModel,
    net: &super::tcn::Net,
    flights: &[&Flight],
) -> anyhow::Result<()> {
    let batch: Vec<FeatureSequence> = flights.iter().take(4).map(|f| sequence(f)).collect();
    let out = runtime.predict_power_w(&batch)?;
    for (f, p) in flights.iter().zip(&out) {
        let reference = net.predict_flight_w(f)?;
        let worst = p
            .iter()
            .zip(&reference)
            .map(|(a, b)| ((*a as f64 - b) / b.abs().max(1.0)).abs())
            .fold(0.0, f64::max);
        anyhow::ensure!(
            worst <= 1e-4,
            "ONNX export of flight {} differs from candle by {worst:e} (relative)",
            f.id
        );
    }
    Ok(())
}

/// A shipped model evaluated with the same metrics (one flight per call).
pub fn evaluate_model(
    name: &str,
    parameters: usize,
    model: &dyn EnergyModel,
    sets: &Sets,
) -> anyhow::Result<Evaluation> {
    let failed = std::cell::Cell::new(None);
    let eval = evaluate(name, parameters, sets, &|f| match model
        .predict_power_w(std::slice::from_ref(&sequence(f)))
    {
        Ok(p) => p[0].iter().map(|&v| v as f64).collect(),
        Err(e) => {
            failed.set(Some(e.to_string()));
            vec![f64::NAN; f.rows.len()]
        }
    });
    match failed.into_inner() {
        Some(e) => Err(anyhow::anyhow!("{name}: {e}")),
        None => Ok(eval),
    }
}

/// Evaluates every model shipped in `models_dir` (liu, s-tcn, b-tcn, those present), plots the
/// best and worst test flights of each TCN, and writes `REPORT.md` and `per-flight.csv`.
pub fn report(
    models_dir: &Path,
    sets: &Sets,
    font: Option<&Path>,
    command: &str,
) -> anyhow::Result<()> {
    crate::plotting::use_font(font)?;
    let mut evals = Vec::new();
    let mut plots = Vec::new();
    for name in ["liu", "s-tcn", "b-tcn"] {
        let manifest = models_dir.join(format!("{name}.json"));
        if !manifest.exists() {
            continue;
        }
        let model = crate::energy::load_model(&manifest)?;
        let value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&manifest)?)?;
        let parameters = value
            .get("parameters")
            .and_then(|p| p.as_u64())
            .unwrap_or(5) as usize;
        let eval = evaluate_model(&model.info().name, parameters, model.as_ref(), sets)?;
        if value.get("onnx_file").is_some() {
            plots.extend(plot_extremes(
                models_dir,
                name,
                model.as_ref(),
                &eval,
                sets,
            )?);
        }
        evals.push(eval);
    }
    // Comparison-only models (the LSTMs) are not shipped; their evaluations are.
    for name in ["s-lstm", "b-lstm"] {
        let path = models_dir.join(format!("{name}-evaluation.json"));
        if path.exists() {
            evals.push(serde_json::from_str(&std::fs::read_to_string(&path)?)?);
        }
    }
    write_report(models_dir, &evals, &plots, sets, command)
}

/// Trains an LSTM baseline, evaluates it, and stores the evaluation for the report.
pub fn train_and_evaluate_lstm(
    name: &str,
    cfg: &super::lstm::LstmConfig,
    sets: &Sets,
    models_dir: &Path,
    progress: &mut dyn FnMut(&EpochReport),
) -> anyhow::Result<Evaluation> {
    let (net, _) =
        super::lstm::train_lstm(cfg, &sets.get("train"), &sets.get("validation"), progress)?;
    let eval = evaluate(name, net.parameter_count(), sets, &|f| {
        net.predict_flight_w(f).expect("forward")
    });
    std::fs::write(
        models_dir.join(format!("{name}-evaluation.json")),
        serde_json::to_string(&eval)? + "\n",
    )?;
    Ok(eval)
}

/// PNGs of the best and worst test flights by MAPE; returns (caption, file name).
fn plot_extremes(
    models_dir: &Path,
    name: &str,
    model: &dyn EnergyModel,
    eval: &Evaluation,
    sets: &Sets,
) -> anyhow::Result<Vec<(String, String)>> {
    let test = &eval
        .per_flight
        .iter()
        .find(|(s, _)| *s == "test")
        .expect("test set")
        .1;
    let best = test
        .iter()
        .min_by(|a, b| a.1.mape_percent.total_cmp(&b.1.mape_percent))
        .expect("flights");
    let worst = test
        .iter()
        .max_by(|a, b| a.1.mape_percent.total_cmp(&b.1.mape_percent))
        .expect("flights");
    let flights = sets.get("test");
    let mut out = Vec::new();
    for (label, (id, m)) in [("best", best), ("worst", worst)] {
        let f = flights
            .iter()
            .find(|f| f.id == *id)
            .expect("flight of the set");
        let p: Vec<f64> = model.predict_power_w(std::slice::from_ref(&sequence(f)))?[0]
            .iter()
            .map(|&v| v as f64)
            .collect();
        let file = format!("{name}-{label}-test-flight.png");
        let caption = format!(
            "{name}, {label} test flight {id}: MAPE {:.2} %, RE {:.2} %",
            m.mape_percent, m.re_percent
        );
        super::plots::plot_power(&models_dir.join(&file), f, &p, &caption)?;
        out.push((caption, file));
    }
    Ok(out)
}

/// The paper's Table (MAPE / RE, %): random set, test set, parameters.
const PAPER: [(&str, f64, f64, f64, f64, usize); 5] = [
    ("Liu 2017 analytical", 14.05, 9.16, 12.70, 7.41, 5),
    ("b-LSTM", 13.58, 10.35, 11.47, 7.57, 84_649),
    ("s-LSTM", 15.35, 11.65, 12.36, 8.24, 5_833),
    ("b-TCN (64 filters)", 10.38, 7.38, 9.06, 5.12, 76_073),
    ("s-TCN (16 filters)", 10.36, 7.56, 9.13, 5.52, 5_225),
];

/// Writes `per-flight.csv` and `REPORT.md` (with the plots' captions and files).
pub fn write_report(
    models_dir: &Path,
    evals: &[Evaluation],
    plots: &[(String, String)],
    sets: &Sets,
    command: &str,
) -> anyhow::Result<()> {
    let mut csv = String::from("model,set,flight,mape_percent,re_percent,energy_error_percent\n");
    for e in evals {
        for (set, rows) in &e.per_flight {
            for (id, m) in rows {
                writeln!(
                    csv,
                    "{},{set},{id},{:.4},{:.4},{:.4}",
                    e.model, m.mape_percent, m.re_percent, m.energy_error_percent
                )?;
            }
        }
    }
    std::fs::write(models_dir.join("per-flight.csv"), csv)?;
    let mut r = String::new();
    writeln!(r, "# Energy models: results on the fixed split\n")?;
    writeln!(
        r,
        "`flightrisk model train` trains and evaluates every model here; `flightrisk model report` re-evaluates \
         the shipped ones and redraws the plots without training. This file was written by `{command}`.\n"
    )?;
    writeln!(
        r,
        "Data: the Matrice 100 flights of Rodrigues et al. (2021), doi:10.1184/R1/12683453, resampled to {SAMPLE_PERIOD_S} s \
         (SHA-256 of the CSVs {}). Split `models/split.json`: {} train, {} validation, {} test flights, and the {} \
         \"random\"-route flights. Metrics are per flight, then averaged over flights: MAPE of power (rows below 100 W \
         excluded), RE = mean relative energy error over sections cut at yaw changes (PELT, L2 cost, penalty {PELT_PENALTY}, \
         sections of at least {MIN_SECTION_STEPS} steps), and the relative error of total flight energy.\n",
        &sets.data_sha256[..16],
        sets.get("train").len(),
        sets.get("validation").len(),
        sets.get("test").len(),
        sets.get("random").len()
    )?;
    writeln!(r, "## Ours\n")?;
    writeln!(
        r,
        "| model | parameters | test MAPE | test RE | test energy | random MAPE | random RE | random energy | validation MAPE |"
    )?;
    writeln!(r, "|---|---|---|---|---|---|---|---|---|")?;
    for e in evals {
        let m = e.means();
        let g = |s: &str, k: &str| m.get(s).and_then(|x| x.get(k)).copied().unwrap_or(f64::NAN);
        writeln!(
            r,
            "| {} | {} | {:.2} % | {:.2} % | {:.2} % | {:.2} % | {:.2} % | {:.2} % | {:.2} % |",
            e.model,
            e.parameters,
            g("test", "mape_percent"),
            g("test", "re_percent"),
            g("test", "energy_error_percent"),
            g("random", "mape_percent"),
            g("random", "re_percent"),
            g("random", "energy_error_percent"),
            g("validation", "mape_percent"),
        )?;
    }
    writeln!(
        r,
        "\n## The paper (Choudhry et al., same protocol, its own split)\n"
    )?;
    writeln!(
        r,
        "| model | parameters | test MAPE | test RE | random MAPE | random RE |"
    )?;
    writeln!(r, "|---|---|---|---|---|---|")?;
    for (name, rm, rr, tm, tr, p) in PAPER {
        writeln!(
            r,
            "| {name} | {p} | {tm:.2} % | {tr:.2} % | {rm:.2} % | {rr:.2} % |"
        )?;
    }
    writeln!(r, "\nPer-flight numbers: `models/per-flight.csv`.")?;
    if !plots.is_empty() {
        writeln!(r, "\n## Predicted against measured power\n")?;
        for (caption, file) in plots {
            writeln!(r, "{caption}\n\n![{caption}]({file})\n")?;
        }
    }
    std::fs::write(models_dir.join("REPORT.md"), r)?;
    Ok(())
}
