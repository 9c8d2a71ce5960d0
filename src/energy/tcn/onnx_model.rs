//! The ONNX TCN. tract-onnx loads every file: one shared decluttered graph with symbolic N and
//! T, and plans optimised per concrete batch shape, cached behind a mutex and shared through
//! `Arc`, so rayon workers can call it concurrently. When the file has our exporter's layout its
//! weights also go to the [`NativeTcn`] kernel, which is checked against tract on a probe flight
//! at load and then runs the inference (several times faster; `cargo bench --bench inference`).
//! [`Runtime::Tract`] keeps tract for everything.

use super::native::NativeTcn;
use super::{STATIC_FEATURES, TIME_VARYING_FEATURES};
use crate::energy::{EnergyError, EnergyModel, FeatureSequence, ModelInfo};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use tract_onnx::prelude::*;

/// Batches are padded to a multiple of this many steps so a handful of plans serves all route
/// lengths. Padding goes at the end, where a causal model cannot see it.
pub const T_BUCKET_STEPS: usize = 128;

/// Sequences per tract call. Measured with `cargo bench --bench inference`: batches of 1 to 4
/// keep the activations in cache (b-TCN: 3.1e5 steps/s at 1, 1.5e5 at 64), so larger batches
/// are cut into runs of this size (a fixed partition, so results do not depend on threads).
pub const SUB_BATCH: usize = 4;

/// Most plans kept; beyond this the cache is cleared (plans are rebuilt in milliseconds).
const MAX_PLANS: usize = 64;

/// A feature's name and unit, in input order.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FeatureSpec {
    pub name: String,
    pub unit: String,
}

/// `models/<name>.json`: identity, input contract, provenance and metrics of an ONNX model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TcnManifest {
    pub name: String,
    pub version: String,
    /// The ONNX file, relative to the manifest.
    pub onnx_file: String,
    pub architecture: String,
    pub parameters: usize,
    pub time_varying_features: Vec<FeatureSpec>,
    pub static_features: Vec<FeatureSpec>,
    /// Output name and unit.
    pub output: FeatureSpec,
    pub sample_period_s: f64,
    pub receptive_field_steps: usize,
    /// Per input feature, [min, max] seen in training.
    pub input_ranges: BTreeMap<String, [f32; 2]>,
    pub split_file: String,
    /// SHA-256 over the training data files used (sorted by flight id).
    pub data_sha256: String,
    pub seed: u64,
    pub epochs_trained: usize,
    /// Metrics per set: mean over flights of MAPE, RE and total-energy error, %.
    pub metrics: BTreeMap<String, BTreeMap<String, f64>>,
    pub generated_by: String,
}

impl TcnManifest {
    /// Feature lists of this crate's networks.
    pub fn feature_specs() -> (Vec<FeatureSpec>, Vec<FeatureSpec>) {
        let spec = |&(n, u): &(&str, &str)| FeatureSpec {
            name: n.into(),
            unit: u.into(),
        };
        (
            TIME_VARYING_FEATURES.iter().map(spec).collect(),
            STATIC_FEATURES.iter().map(spec).collect(),
        )
    }
}

/// Largest relative difference between the native kernel and tract on the load-time probe.
const NATIVE_TOLERANCE: f32 = 1e-4;

/// Which engine runs the inference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Runtime {
    /// The native kernel where the file has our layout and agrees with tract, else tract.
    Fastest,
    /// tract for everything.
    Tract,
}

/// An ONNX power model.
pub struct OnnxEnergyModel {
    info: ModelInfo,
    graph: TypedModel,
    plans: Mutex<HashMap<(usize, usize), Arc<TypedSimplePlan>>>,
    native: Option<NativeTcn>,
}

impl std::fmt::Debug for OnnxEnergyModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxEnergyModel")
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

fn load_err(path: &Path, e: impl std::fmt::Display) -> EnergyError {
    EnergyError::Load {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

impl OnnxEnergyModel {
    /// Loads a manifest and its ONNX file, checking the input contract.
    pub fn load(manifest_path: &Path) -> Result<(Self, TcnManifest), EnergyError> {
        Self::load_with(manifest_path, Runtime::Fastest)
    }

    /// [`Self::load`] with a choice of runtime.
    pub fn load_with(
        manifest_path: &Path,
        runtime: Runtime,
    ) -> Result<(Self, TcnManifest), EnergyError> {
        let text =
            std::fs::read_to_string(manifest_path).map_err(|e| load_err(manifest_path, e))?;
        let manifest: TcnManifest =
            serde_json::from_str(&text).map_err(|e| load_err(manifest_path, e))?;
        let (tv, st) = TcnManifest::feature_specs();
        if manifest.time_varying_features != tv || manifest.static_features != st {
            return Err(load_err(
                manifest_path,
                "feature lists differ from the ones this build feeds",
            ));
        }
        let onnx_path: PathBuf = manifest_path
            .parent()
            .unwrap_or(Path::new("."))
            .join(&manifest.onnx_file);
        let bytes = std::fs::read(&onnx_path).map_err(|e| load_err(&onnx_path, e))?;
        let info = ModelInfo {
            name: manifest.name.clone(),
            version: manifest.version.clone(),
            sample_period_s: manifest.sample_period_s,
            // Every weight is one multiply-add per step.
            flops_per_step: Some(2.0 * manifest.parameters as f64),
            runtime: String::new(),
        };
        let model = Self::from_onnx_bytes_with(&bytes, info, runtime)
            .map_err(|e| load_err(&onnx_path, e))?;
        Ok((model, manifest))
    }

    /// Builds the model from ONNX bytes (symbolic N and T kept until a batch shape is known).
    pub fn from_onnx_bytes(bytes: &[u8], info: ModelInfo) -> TractResult<Self> {
        Self::from_onnx_bytes_with(bytes, info, Runtime::Fastest)
    }

    /// [`Self::from_onnx_bytes`] with a choice of runtime.
    pub fn from_onnx_bytes_with(
        bytes: &[u8],
        mut info: ModelInfo,
        runtime: Runtime,
    ) -> TractResult<Self> {
        let graph = tract_onnx::onnx()
            .model_for_read(&mut &bytes[..])?
            .into_typed()?
            .into_decluttered()?;
        info.runtime = "tract".into();
        let mut model = Self {
            info,
            graph,
            plans: Mutex::new(HashMap::new()),
            native: None,
        };
        if runtime == Runtime::Fastest
            && let Some(w) = super::onnx_import::weights_from_onnx(bytes)
        {
            let native = NativeTcn::new(&w);
            let probe = [probe_sequence()];
            let want = model.run(&probe)?;
            let got = native.forward(&probe[0]);
            let worst = got
                .iter()
                .zip(&want[0])
                .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
                .fold(0.0f32, f32::max);
            if worst <= NATIVE_TOLERANCE {
                model.info.runtime = format!("native-{}", native.isa().as_str());
                model.native = Some(native);
            } else {
                tracing::warn!(
                    model = %model.info.name,
                    worst,
                    "native TCN kernel disagrees with tract on the probe; using tract"
                );
            }
        }
        Ok(model)
    }

    /// The plan for batches of `n` sequences of `t` steps, optimised for that shape.
    fn plan(&self, n: usize, t: usize) -> TractResult<Arc<TypedSimplePlan>> {
        if let Some(p) = self.plans.lock().expect("plan cache").get(&(n, t)) {
            return Ok(p.clone());
        }
        let subs: HashMap<Symbol, TDim> = [
            (self.graph.sym("N"), (n as i64).into()),
            (self.graph.sym("T"), (t as i64).into()),
        ]
        .into_iter()
        .collect();
        let plan = self
            .graph
            .set_symbols(&subs)?
            .into_optimized()?
            .into_runnable()?;
        let mut cache = self.plans.lock().expect("plan cache");
        if cache.len() >= MAX_PLANS {
            cache.clear();
        }
        cache.insert((n, t), plan.clone());
        Ok(plan)
    }

    fn run(&self, batch: &[FeatureSequence]) -> TractResult<Vec<Vec<f32>>> {
        let n = batch.len();
        let longest = batch.iter().map(|s| s.rows.len()).max().unwrap_or(0).max(1);
        let t = longest.div_ceil(T_BUCKET_STEPS) * T_BUCKET_STEPS;
        let mut tv = vec![0.0f32; n * t * 5];
        let mut st = vec![0.0f32; n * 2];
        for (i, s) in batch.iter().enumerate() {
            for k in 0..t {
                let Some(r) = s.rows.get(k).or(s.rows.last()) else {
                    break;
                };
                tv[(i * t + k) * 5..(i * t + k) * 5 + 5].copy_from_slice(&r.to_array());
            }
            st[i * 2] = s.density_kgpm3;
            st[i * 2 + 1] = s.payload_kg;
        }
        let tv = tract_ndarray::Array3::from_shape_vec((n, t, 5), tv)?.into_tensor();
        let st = tract_ndarray::Array2::from_shape_vec((n, 2), st)?.into_tensor();
        let out = self.plan(n, t)?.run(tvec!(tv.into(), st.into()))?;
        let power = out[0].to_plain_array_view::<f32>()?;
        Ok(batch
            .iter()
            .enumerate()
            .map(|(i, s)| (0..s.rows.len()).map(|k| power[[i, k]]).collect())
            .collect())
    }
}

impl EnergyModel for OnnxEnergyModel {
    fn info(&self) -> &ModelInfo {
        &self.info
    }

    fn predict_power_w(&self, batch: &[FeatureSequence]) -> Result<Vec<Vec<f32>>, EnergyError> {
        if let Some(native) = &self.native {
            return Ok(batch.iter().map(|s| native.forward(s)).collect());
        }
        let mut out = Vec::with_capacity(batch.len());
        for part in batch.chunks(SUB_BATCH) {
            out.extend(self.run(part).map_err(|e| EnergyError::Inference {
                model: self.info.name.clone(),
                reason: e.to_string(),
            })?);
        }
        Ok(out)
    }

    fn stream(&self) -> Box<dyn crate::energy::PowerStream + '_> {
        match &self.native {
            Some(native) => Box::new(native.stream()),
            None => Box::new(crate::energy::BufferedStream::new(self)),
        }
    }
}

/// A deterministic 40 s flight-like sequence (take-off, cruise with a turn, descent) that
/// exercises every input across its usual range.
fn probe_sequence() -> FeatureSequence {
    use crate::energy::FeatureRow;
    FeatureSequence {
        rows: (0..400)
            .map(|k| {
                let t = k as f32 * 0.1;
                let speed = 10.0 * (t / 20.0 * std::f32::consts::PI).sin().abs();
                let heading = 0.05 * t;
                FeatureRow {
                    airspeed_mps: speed,
                    airspeed_x_mps: speed * heading.cos(),
                    airspeed_y_mps: speed * heading.sin(),
                    vertspd_mps: 2.0 * (t / 7.0).cos(),
                    aoa_rad: -0.02 * speed + 0.01 * (t / 3.0).sin(),
                }
            })
            .collect(),
        density_kgpm3: 1.2,
        payload_kg: 0.3,
    }
}

#[cfg(test)]
mod tests {
    use super::super::weights::tests::{random_sequence, random_tcn};
    use super::*;
    use crate::energy::tcn::export_onnx;

    fn info() -> ModelInfo {
        ModelInfo {
            name: "test".into(),
            version: "0".into(),
            sample_period_s: 0.1,
            flops_per_step: None,
            runtime: String::new(),
        }
    }

    /// Export, load with each runtime, and compare with the reference forward pass, for a batch
    /// of sequences of different lengths (so padding and plan caching are exercised).
    #[test]
    fn onnx_round_trip_matches_reference_forward() {
        for (filters, runtime) in [16, 64]
            .into_iter()
            .flat_map(|f| [(f, Runtime::Tract), (f, Runtime::Fastest)])
        {
            let w = random_tcn(filters, 11);
            let bytes = export_onnx(&w, "test");
            let model = OnnxEnergyModel::from_onnx_bytes_with(&bytes, info(), runtime).unwrap();
            match runtime {
                Runtime::Tract => assert_eq!(model.info().runtime, "tract"),
                Runtime::Fastest => assert!(model.info().runtime.starts_with("native-")),
            }
            let batch: Vec<FeatureSequence> = [150, 300, 77]
                .iter()
                .enumerate()
                .map(|(i, &n)| random_sequence(n, i as u64))
                .collect();
            let out = model.predict_power_w(&batch).unwrap();
            for (seq, p) in batch.iter().zip(&out) {
                let r = w.forward(seq);
                assert_eq!(p.len(), r.len());
                for (a, b) in p.iter().zip(&r) {
                    assert!(
                        (a - b).abs() <= 1e-4 * b.abs().max(1.0),
                        "filters {filters}: {a} vs {b}"
                    );
                }
            }
            // Same answer alone as in a batch.
            let single = model.predict_power_w(&batch[1..2]).unwrap();
            for (a, b) in single[0].iter().zip(&out[1]) {
                assert!((a - b).abs() <= 1e-4 * b.abs().max(1.0));
            }
        }
    }
}
