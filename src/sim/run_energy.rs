//! A run's energy taken from its samples as it flies: each sample becomes the energy model's
//! feature row at once (with the attitude's trigonometry the dynamics computed), and the rows
//! go through the model's [`PowerStream`] a stretch at a time, so a run holds at most
//! [`STREAM_ROWS`] rows and the model's receptive field however long it flies.
//!
//! A sortie's convolutions run once; each of its segments (a payload between two changes) gets
//! the model's head at its own payload over its own rows, the boundary row in both. The
//! energies are bit for bit those of evaluating each segment's sequence from its sortie's start
//! (`energy_matches_the_whole_sequences` in the tests).

use super::{FlightRecorder, Scenario};
use crate::energy::{EnergyError, EnergySum, FeatureRow, FlightSample, PowerStream, StreamPart};
use crate::vehicle::AttitudeTrig;
use crate::vehicle::calibration::AnemometerReader;
use std::time::{Duration, Instant};

/// Rows a run holds before the stream takes them (61 minutes at 10 Hz, some 740 kB): a
/// whole number of the TCN's 256-step blocks, and longer than most sorties, so that a failed
/// run has usually cost no inference.
pub const STREAM_ROWS: usize = 144 * 256;

/// One segment of the current sortie.
#[derive(Debug, Clone, Copy)]
struct SortieSegment {
    /// Its first row, counted from the sortie's start.
    first_row: usize,
    /// Total mass, kg (the mass scaling's input).
    total_kg: f64,
    /// The model's payload input, kg.
    model_payload_kg: f32,
    /// Index in the flight's segments.
    index: usize,
}

/// The [`FlightRecorder`] of a Monte Carlo run: its segments' energies as the model gives
/// them (before the prediction-error factor).
pub struct RunEnergy<'a> {
    scn: &'a Scenario,
    /// The model's name, for errors.
    model: &'a str,
    reader: AnemometerReader,
    stream: &'a mut dyn PowerStream,
    /// Rows of the current sortie the stream has not taken yet.
    rows: Vec<FeatureRow>,
    /// Rows of the current sortie the stream has taken.
    taken: usize,
    segments: Vec<SortieSegment>,
    energies: Vec<EnergySum>,
    /// Rows held before the stream takes them.
    stream_rows: usize,
    inference: Duration,
    error: Option<EnergyError>,
}

impl<'a> RunEnergy<'a> {
    pub fn new(scn: &'a Scenario, model: &'a str, stream: &'a mut dyn PowerStream) -> Self {
        let stream_rows = STREAM_ROWS.next_multiple_of(stream.block_rows());
        let nominal_rows = (scn.nominal_airborne_s() / scn.sim.sample_period_s) as usize + 64;
        Self {
            scn,
            model,
            reader: scn.anemometer.reader(),
            rows: Vec::with_capacity(nominal_rows.min(stream_rows)),
            taken: 0,
            segments: Vec::new(),
            energies: Vec::new(),
            stream_rows,
            stream,
            inference: Duration::ZERO,
            error: None,
        }
    }

    /// Holds at most `rows` rows (rounded up to the stream's blocks) before the stream takes
    /// them, instead of [`STREAM_ROWS`].
    pub fn with_stream_rows(mut self, rows: usize) -> Self {
        self.stream_rows = rows.max(1).next_multiple_of(self.stream.block_rows());
        self
    }

    /// CPU time spent in the model so far.
    pub fn inference(&self) -> Duration {
        self.inference
    }

    /// The energy of each segment of a completed flight, kJ, after the stream has taken the
    /// last rows; the model's error, if any call failed. [`Self::inference`] counts the last
    /// rows' time after it.
    pub fn finish(&mut self) -> Result<Vec<f64>, EnergyError> {
        self.flush();
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let dt = self.scn.sim.sample_period_s;
        Ok(self.energies.iter().map(|e| e.kj(dt)).collect())
    }

    /// Whether a model call failed (the run's energy is then lost and the rows are dropped).
    pub fn failed(&self) -> bool {
        self.error.is_some()
    }

    fn open_segment(&mut self, payload_kg: f64, first_row: usize) {
        let total_kg = self.scn.vehicle.mass_kg + payload_kg;
        self.segments.push(SortieSegment {
            first_row,
            total_kg,
            model_payload_kg: self.scn.mass_scaling.model_payload_kg(total_kg) as f32,
            index: self.energies.len(),
        });
        self.energies.push(EnergySum::default());
    }

    /// Gives the held rows to the stream and adds their power to the segments' energies.
    fn flush(&mut self) {
        if self.rows.is_empty() || self.error.is_some() {
            return;
        }
        let start = Instant::now();
        let (from, to) = (self.taken, self.taken + self.rows.len());
        // Segment j holds rows first_j ..= first_(j+1) (the boundary row is shared).
        let spans: Vec<(SortieSegment, std::ops::Range<usize>)> = self
            .segments
            .iter()
            .enumerate()
            .filter_map(|(j, s)| {
                let end = self.segments.get(j + 1).map_or(to, |n| n.first_row + 1);
                let (lo, hi) = (s.first_row.max(from), end.min(to));
                (lo < hi).then(|| (*s, lo - from..hi - from))
            })
            .collect();
        let parts: Vec<StreamPart> = spans
            .iter()
            .map(|(s, rows)| StreamPart {
                rows: rows.clone(),
                payload_kg: s.model_payload_kg,
            })
            .collect();
        match self.stream.advance(&self.rows, &parts) {
            Ok(powers) if powers.len() == parts.len() => {
                for ((s, rows), mut p) in spans.into_iter().zip(powers) {
                    if p.len() != rows.len() {
                        self.error = Some(shape_error(self.model));
                        break;
                    }
                    let rows = &self.rows[rows];
                    self.scn.mass_scaling.scale_rows(rows, s.total_kg, &mut p);
                    let sum = &mut self.energies[s.index];
                    p.iter().for_each(|&w| sum.push(w));
                }
            }
            Ok(_) => self.error = Some(shape_error(self.model)),
            Err(e) => self.error = Some(e),
        }
        self.taken = to;
        self.rows.clear();
        self.inference += start.elapsed();
    }
}

fn shape_error(model: &str) -> EnergyError {
    EnergyError::Inference {
        model: model.to_string(),
        reason: "output shape does not match the input rows".into(),
    }
}

impl FlightRecorder for RunEnergy<'_> {
    fn start_sortie(&mut self, payload_kg: f64) {
        self.flush();
        self.stream.start(self.scn.density_kgpm3 as f32);
        self.taken = 0;
        self.segments.clear();
        self.open_segment(payload_kg, 0);
    }

    fn sample(&mut self, s: &FlightSample, trig: &AttitudeTrig) {
        if self.rows.len() >= self.stream_rows {
            self.flush();
        }
        if self.error.is_none() {
            self.rows.push(FeatureRow::from_trig(s, &self.reader, trig));
        }
    }

    fn change_payload(&mut self, payload_kg: f64) {
        if self.error.is_some() {
            return;
        }
        let last = self.taken + self.rows.len() - 1;
        self.open_segment(payload_kg, last);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::{EnergyModel, energy_kj, features_from_samples, load_model};
    use crate::math::Vec3;
    use crate::sim::{
        FlightOutcome, GroundStop, PayloadChange, PredictionError, Route, SimParams,
        TurbulenceSpec, WindSpec, run_rng, simulate_flight, simulate_flight_into,
    };
    use crate::vehicle::FlightProfile;
    use crate::wind::InletDistribution;

    /// A delivery: up, out 300 m with 0.5 kg, 0.25 kg lowered in a hover, down, 30 s on the
    /// ground leaving the rest, up and back: two sorties, three segments.
    fn delivery() -> Scenario {
        let p = |x: f64, z: f64| Vec3::new(x, 0.0, z);
        let points = vec![
            p(0.0, 0.0),
            p(0.0, 20.0),
            p(300.0, 20.0),
            p(300.0, 0.0),
            p(300.0, 20.0),
            p(0.0, 20.0),
            p(0.0, 0.0),
        ];
        let mut hover_s = vec![0.0; points.len()];
        hover_s[2] = 5.0;
        let route = Route::new(points, hover_s, 10.0)
            .unwrap()
            .with_stops(
                vec![GroundStop {
                    waypoint: 3,
                    wait_s: 30.0,
                }],
                vec![
                    PayloadChange {
                        waypoint: 2,
                        payload_kg: 0.25,
                    },
                    PayloadChange {
                        waypoint: 3,
                        payload_kg: 0.0,
                    },
                ],
            )
            .unwrap();
        let profile = FlightProfile::default();
        Scenario {
            route,
            vehicle: crate::vehicle::VehicleParams::default(),
            controller: profile.controller(),
            anemometer: profile.anemometer(),
            payload_kg: 0.5,
            mass_scaling: crate::energy::MassScaling::m100(),
            density_kgpm3: 1.2,
            wind: WindSpec {
                site: None,
                inlet: InletDistribution::fixed(250.0, 4.0).unwrap(),
                turbulence: TurbulenceSpec::Dryden { w20_mps: None },
            },
            prediction_error: PredictionError::NONE,
            sim: SimParams::default(),
        }
    }

    /// Each segment's energy the way the whole-flight path computes it: the segment's sequence
    /// from its sortie's start at its payload, through the model in one call.
    fn whole_sequences(scn: &Scenario, model: &dyn EnergyModel, f: &FlightOutcome) -> Vec<f64> {
        f.segments
            .iter()
            .map(|seg| {
                let total_kg = scn.vehicle.mass_kg + seg.payload_kg;
                let seq = features_from_samples(
                    &f.samples[seg.sortie_start..seg.samples.end],
                    scn.density_kgpm3,
                    scn.mass_scaling.model_payload_kg(total_kg),
                    &scn.anemometer,
                );
                let mut p = model
                    .predict_power_w(std::slice::from_ref(&seq))
                    .unwrap()
                    .remove(0);
                scn.mass_scaling.scale_power(&seq, total_kg, &mut p);
                energy_kj(
                    &p[seg.samples.start - seg.sortie_start..],
                    scn.sim.sample_period_s,
                )
            })
            .collect()
    }

    #[test]
    fn energy_matches_the_whole_sequences() {
        let scn = delivery();
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
        for name in ["s-tcn.json", "liu.json"] {
            let model = load_model(&root.join(name)).unwrap();
            for run in 0..3 {
                let flight = simulate_flight(&scn, &mut run_rng(5, run));
                assert!(flight.failure.is_none());
                assert_eq!(flight.segments.len(), 3);
                let want: Vec<u64> = whole_sequences(&scn, model.as_ref(), &flight)
                    .iter()
                    .map(|e| e.to_bits())
                    .collect();
                // The model's own stream, and the buffered one every model has, each taking
                // the rows in one piece per sortie and in blocks that split segments.
                let mut own = model.stream();
                let mut buffered = crate::energy::BufferedStream::new(model.as_ref());
                let streams: [&mut dyn PowerStream; 2] = [own.as_mut(), &mut buffered];
                for stream in streams {
                    for rows in [STREAM_ROWS, 512, 256] {
                        let mut rec =
                            RunEnergy::new(&scn, "test", &mut *stream).with_stream_rows(rows);
                        let end = simulate_flight_into(&scn, &mut run_rng(5, run), &mut rec);
                        assert_eq!(end.flight_time_s, flight.flight_time_s);
                        let got: Vec<u64> =
                            rec.finish().unwrap().iter().map(|e| e.to_bits()).collect();
                        assert_eq!(got, want, "{name}, run {run}, blocks of {rows} rows");
                    }
                }
            }
        }
    }
}
