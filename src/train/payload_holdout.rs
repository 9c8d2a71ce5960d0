//! The cross-payload hold-out: how well the energy model answers for a mass it never saw.
//!
//! An s-TCN and a Liu fit are trained on the training and validation flights that carried 0 or
//! 250 g, then every way of answering for the 500 g flights is scored on the test and
//! random-route 500 g flights (none of which any of them saw):
//! - the hold-out network fed 0.5 kg (the network extrapolating its payload input);
//! - the hold-out network at its heaviest trained 0.25 kg, scaled to 0.5 kg by the hold-out Liu
//!   fit ([`crate::energy::MassScaling`], what the service does past the trained totals);
//! - the hold-out Liu fit alone;
//! - the shipped s-TCN, trained on all payloads, as the reference.

use super::data::Flight;
use super::metrics::{energy_j, mape_percent};
use super::pipeline::{SAMPLE_PERIOD_S, Sets};
use super::tcn::{EpochReport, TcnConfig, train_tcn};
use crate::energy::{FeatureSequence, LiuParams, MassScaling};
use std::fmt::Write as _;

/// A flight's predicted power, W per step.
type Predict<'a> = dyn Fn(&Flight) -> anyhow::Result<Vec<f64>> + 'a;

/// The payloads the hold-out trains on are below this, kg.
const HELD_OUT_KG: f64 = 0.5;
/// The heaviest payload the hold-out trains on, kg.
const HEAVIEST_KEPT_KG: f64 = 0.25;

/// One way of answering, scored on one set of flights.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Score {
    pub predictor: String,
    pub set: String,
    pub flights: usize,
    /// Mean over flights of the per-step power MAPE (rows below 100 W excluded).
    pub step_mape_percent: f64,
    /// Mean over flights of the signed error of the flight's energy.
    pub energy_bias_percent: f64,
    /// Mean over flights of the absolute error of the flight's energy.
    pub energy_mape_percent: f64,
}

/// The hold-out's scores and what it trained on.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Holdout {
    pub train_flights: usize,
    pub validation_flights: usize,
    pub epochs: usize,
    pub scores: Vec<Score>,
}

/// Trains the hold-out models on `sets` and scores them beside `shipped` (the s-TCN trained on
/// every payload, predicting a flight's power).
pub fn run(
    sets: &Sets,
    cfg: &TcnConfig,
    shipped: &Predict,
    progress: &mut dyn FnMut(&EpochReport),
) -> anyhow::Result<Holdout> {
    let kept = |set: &str| -> Vec<&Flight> {
        sets.get(set)
            .into_iter()
            .filter(|f| f.payload_kg < HELD_OUT_KG - 1e-9)
            .collect()
    };
    let (train, validation) = (kept("train"), kept("validation"));
    let (net, epochs) = train_tcn(cfg, &train, &validation, &mut |r| {
        progress(r);
        std::ops::ControlFlow::Continue(())
    })?;
    let liu = super::fit_liu_on(&train, crate::vehicle::VehicleParams::default().mass_kg);
    let scaling = MassScaling {
        fitted_airframe_kg: liu.mass_kg,
        trained_payload_kg: (0.0, HEAVIEST_KEPT_KG),
        physics: liu,
    };
    let net_at = |f: &Flight, payload_kg: f64| -> anyhow::Result<Vec<f64>> {
        let g = Flight {
            payload_kg,
            ..f.clone()
        };
        Ok(net.predict_flight_w(&g)?)
    };
    let scaled = |f: &Flight| -> anyhow::Result<Vec<f64>> {
        let p = net_at(f, scaling.model_payload_kg(liu.mass_kg + f.payload_kg))?;
        let mut p32: Vec<f32> = p.iter().map(|&v| v as f32).collect();
        let seq = FeatureSequence {
            rows: f.rows.clone(),
            density_kgpm3: f.density_kgpm3 as f32,
            payload_kg: f.payload_kg as f32,
        };
        scaling.scale_power(&seq, liu.mass_kg + f.payload_kg, &mut p32);
        Ok(p32.iter().map(|&v| v as f64).collect())
    };
    let physics = |f: &Flight| -> anyhow::Result<Vec<f64>> { Ok(liu_power(&liu, f)) };
    let fed = |f: &Flight| net_at(f, f.payload_kg);
    let predictors: [(&str, &Predict); 4] = [
        ("shipped s-TCN (trained on 0, 250 and 500 g)", shipped),
        ("hold-out s-TCN fed 500 g", &fed),
        (
            "hold-out s-TCN at 250 g, scaled by the hold-out Liu fit",
            &scaled,
        ),
        ("hold-out Liu fit", &physics),
    ];
    let mut scores = Vec::new();
    for set in ["test", "random"] {
        let heavy: Vec<&Flight> = sets
            .get(set)
            .into_iter()
            .filter(|f| f.payload_kg >= HELD_OUT_KG - 1e-9)
            .collect();
        for (name, predict) in predictors {
            scores.push(score(name, &format!("{set}, 500 g"), &heavy, predict)?);
        }
    }
    // The hold-out network on what it was trained for, so that a poor 500 g figure is not
    // mistaken for a poor network.
    let light = kept("test");
    for (name, predict) in &predictors[..2] {
        let name = name.replace("fed 500 g", "on its own payloads");
        scores.push(score(&name, "test, 0 and 250 g", &light, *predict)?);
    }
    Ok(Holdout {
        train_flights: train.len(),
        validation_flights: validation.len(),
        epochs,
        scores,
    })
}

fn liu_power(liu: &LiuParams, f: &Flight) -> Vec<f64> {
    f.rows
        .iter()
        .map(|r| liu.power_of_row(r, f.payload_kg))
        .collect()
}

fn score(
    predictor: &str,
    set: &str,
    flights: &[&Flight],
    predict: &Predict,
) -> anyhow::Result<Score> {
    anyhow::ensure!(!flights.is_empty(), "no flights in {set}");
    // (step MAPE, signed energy error) per flight.
    let per_flight = flights
        .iter()
        .map(|f| {
            let p = predict(f)?;
            let measured_j = energy_j(&f.power_w, SAMPLE_PERIOD_S);
            let error = 100.0 * (energy_j(&p, SAMPLE_PERIOD_S) - measured_j) / measured_j;
            Ok((mape_percent(&p, &f.power_w), error))
        })
        .collect::<anyhow::Result<Vec<(f64, f64)>>>()?;
    let mean = |x: &dyn Fn(&(f64, f64)) -> f64| {
        per_flight.iter().map(x).sum::<f64>() / per_flight.len() as f64
    };
    Ok(Score {
        predictor: predictor.into(),
        set: set.into(),
        flights: flights.len(),
        step_mape_percent: mean(&|m| m.0),
        energy_bias_percent: mean(&|m| m.1),
        energy_mape_percent: mean(&|m| m.1.abs()),
    })
}

/// The hold-out as Markdown, with the command that wrote it.
pub fn markdown(h: &Holdout, command: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Cross-payload hold-out: the energy model at a mass it never saw\n\n\
         Written by `{command}`.\n\n\
         An s-TCN (the shipped architecture and seed, {} epochs) and a Liu fit were trained on the \
         {} training and {} validation flights that carried 0 or 250 g, none of the 500 g ones. \
         Every row below scores a way of answering on flights none of these models saw. The \
         shipped s-TCN was trained on all payloads (the 500 g training flights included) and is \
         the reference: the gap to it is what not having flown a mass costs.\n\n\
         Per step: MAPE of power (rows below 100 W excluded). Route level: the error of each \
         flight's energy, signed (bias) and absolute (MAPE), averaged over flights. The service \
         answers past its trained totals as the third row of each set does \
         ([`MassScaling`](../src/energy/mass.rs)).\n",
        h.epochs, h.train_flights, h.validation_flights
    );
    let _ = writeln!(
        s,
        "| set | flights | predictor | step MAPE | energy bias | energy MAPE |\n|---|---|---|---|---|---|"
    );
    for r in &h.scores {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.2} % | {:+.2} % | {:.2} % |",
            r.set,
            r.flights,
            r.predictor,
            r.step_mape_percent,
            r.energy_bias_percent,
            r.energy_mape_percent
        );
    }
    s
}
