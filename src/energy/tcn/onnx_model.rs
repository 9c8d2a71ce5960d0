//! The ONNX TCN. The default build runs files of our exporter's layout: the reader
//! ([`super::weights_from_onnx`]) takes the weights out and checks that the graph is the one the
//! exporter writes for them, and the [`NativeTcn`] kernel runs them, checked at load against the
//! reference forward pass on a probe flight. With `--features tract` (which `train` turns on),
//! tract-onnx checks the kernel too and runs files of any other layout; `Runtime::Tract` keeps
//! tract for everything (the benches' baseline).

use super::native::NativeTcn;
#[cfg(feature = "tract")]
use super::onnx_tract::TractTcn;
use super::{STATIC_FEATURES, TIME_VARYING_FEATURES};
use crate::energy::{EnergyError, EnergyModel, FeatureSequence, ModelInfo};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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

/// Largest relative difference between the native kernel and the reference (or tract) on the
/// load-time probe.
const NATIVE_TOLERANCE: f32 = 1e-4;

/// Which engine runs the inference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Runtime {
    /// The native kernel where the file has our layout (and, with tract, agrees with it).
    Fastest,
    /// tract for everything.
    #[cfg(feature = "tract")]
    Tract,
}

/// Why an ONNX file could not become a model.
#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    #[error(
        "the graph is not the layout flightrisk's exporter writes, the only one this build runs \
         (a build with `--features tract` runs other ONNX files through tract)"
    )]
    ForeignLayout,
    #[error(
        "the native TCN kernel ({isa}) disagrees with the reference forward pass on the probe \
         flight: worst relative difference {worst:.1e}"
    )]
    KernelDisagrees { isa: &'static str, worst: f32 },
    #[cfg(feature = "tract")]
    #[error("tract: {0:#}")]
    Tract(tract_onnx::prelude::TractError),
}

#[cfg(feature = "tract")]
impl From<tract_onnx::prelude::TractError> for OnnxError {
    fn from(e: tract_onnx::prelude::TractError) -> Self {
        Self::Tract(e)
    }
}

enum Engine {
    Native(NativeTcn),
    #[cfg(feature = "tract")]
    Tract(TractTcn),
}

/// An ONNX power model.
pub struct OnnxEnergyModel {
    info: ModelInfo,
    engine: Engine,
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

    /// Builds the model from ONNX bytes.
    pub fn from_onnx_bytes(bytes: &[u8], info: ModelInfo) -> Result<Self, OnnxError> {
        Self::from_onnx_bytes_with(bytes, info, Runtime::Fastest)
    }

    /// [`Self::from_onnx_bytes`] with a choice of runtime.
    pub fn from_onnx_bytes_with(
        bytes: &[u8],
        info: ModelInfo,
        runtime: Runtime,
    ) -> Result<Self, OnnxError> {
        match runtime {
            Runtime::Fastest => {}
            #[cfg(feature = "tract")]
            Runtime::Tract => return Ok(Self::on_tract(TractTcn::new(bytes)?, info)),
        }
        let Some(weights) = super::onnx_import::weights_from_onnx(bytes) else {
            #[cfg(feature = "tract")]
            return Ok(Self::on_tract(TractTcn::new(bytes)?, info));
            #[cfg(not(feature = "tract"))]
            return Err(OnnxError::ForeignLayout);
        };
        let native = NativeTcn::new(&weights);
        let probe = probe_sequence();
        let got = native.forward(&probe);
        let worst = worst_relative(&got, &weights.forward(&probe));
        if worst > NATIVE_TOLERANCE {
            return Err(OnnxError::KernelDisagrees {
                isa: native.isa().as_str(),
                worst,
            });
        }
        #[cfg(feature = "tract")]
        {
            let tract = TractTcn::new(bytes)?;
            let want = tract.predict_power_w(std::slice::from_ref(&probe))?;
            let worst = worst_relative(&got, &want[0]);
            if worst > NATIVE_TOLERANCE {
                tracing::warn!(
                    model = %info.name,
                    worst,
                    "native TCN kernel disagrees with tract on the probe; using tract"
                );
                return Ok(Self::on_tract(tract, info));
            }
        }
        let runtime = format!("native-{}", native.isa().as_str());
        Ok(Self {
            info: ModelInfo { runtime, ..info },
            engine: Engine::Native(native),
        })
    }

    #[cfg(feature = "tract")]
    fn on_tract(tract: TractTcn, info: ModelInfo) -> Self {
        Self {
            info: ModelInfo {
                runtime: "tract".into(),
                ..info
            },
            engine: Engine::Tract(tract),
        }
    }
}

/// Largest difference of `got` from `want`, relative to `want` (or to 1 W below 1 W).
fn worst_relative(got: &[f32], want: &[f32]) -> f32 {
    got.iter()
        .zip(want)
        .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
        .fold(0.0f32, f32::max)
}

impl EnergyModel for OnnxEnergyModel {
    fn info(&self) -> &ModelInfo {
        &self.info
    }

    fn predict_power_w(&self, batch: &[FeatureSequence]) -> Result<Vec<Vec<f32>>, EnergyError> {
        match &self.engine {
            Engine::Native(native) => Ok(batch.iter().map(|s| native.forward(s)).collect()),
            #[cfg(feature = "tract")]
            Engine::Tract(tract) => {
                tract
                    .predict_power_w(batch)
                    .map_err(|e| EnergyError::Inference {
                        model: self.info.name.clone(),
                        reason: e.to_string(),
                    })
            }
        }
    }

    fn stream(&self) -> Box<dyn crate::energy::PowerStream + '_> {
        match &self.engine {
            Engine::Native(native) => Box::new(native.stream()),
            #[cfg(feature = "tract")]
            Engine::Tract(_) => Box::new(crate::energy::BufferedStream::new(self)),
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

    /// The runtimes this build has.
    fn runtimes() -> Vec<Runtime> {
        vec![
            Runtime::Fastest,
            #[cfg(feature = "tract")]
            Runtime::Tract,
        ]
    }

    /// Export, load with each runtime, and compare with the reference forward pass, for a batch
    /// of sequences of different lengths (so padding and plan caching are exercised). Through
    /// tract, this is the check that the exported graph means what the reference computes.
    #[test]
    fn onnx_round_trip_matches_reference_forward() {
        for (filters, runtime) in [16, 64]
            .into_iter()
            .flat_map(|f| runtimes().into_iter().map(move |r| (f, r)))
        {
            let w = random_tcn(filters, 11);
            let bytes = export_onnx(&w, "test");
            let model = OnnxEnergyModel::from_onnx_bytes_with(&bytes, info(), runtime).unwrap();
            match runtime {
                #[cfg(feature = "tract")]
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

    /// A file of another layout is refused by name without tract, and run by tract with it.
    #[test]
    fn a_foreign_layout_is_refused_or_run_by_tract() {
        use super::super::onnx_proto::ModelProto;
        use prost::Message;
        let w = random_tcn(16, 3);
        let mut m = ModelProto::decode(&export_onnx(&w, "t")[..]).unwrap();
        // Another graph: the block's first ReLU doubled (still valid ONNX, not our layout).
        let g = m.graph.as_mut().unwrap();
        let relu = g.node.iter().position(|n| n.op_type == "Relu").unwrap();
        let out = g.node[relu].output[0].clone();
        for n in &mut g.node {
            for i in &mut n.input {
                if *i == out {
                    *i = "relu_again".into();
                }
            }
        }
        let mut again = g.node[relu].clone();
        again.input = vec![out];
        again.output = vec!["relu_again".into()];
        again.name = "relu_again".into();
        g.node.insert(relu + 1, again);
        let bytes = m.encode_to_vec();
        let loaded = OnnxEnergyModel::from_onnx_bytes(&bytes, info());
        #[cfg(not(feature = "tract"))]
        {
            let e = loaded.unwrap_err();
            assert!(matches!(e, OnnxError::ForeignLayout), "{e}");
            assert!(e.to_string().contains("--features tract"), "{e}");
        }
        #[cfg(feature = "tract")]
        {
            let model = loaded.unwrap();
            assert_eq!(model.info().runtime, "tract");
            // ReLU is idempotent: the same power as the reference.
            let seq = random_sequence(90, 4);
            let p = model.predict_power_w(std::slice::from_ref(&seq)).unwrap();
            for (a, b) in p[0].iter().zip(&w.forward(&seq)) {
                assert!((a - b).abs() <= 1e-4 * b.abs().max(1.0), "{a} vs {b}");
            }
        }
    }

    /// The shipped models run on the native kernel, which tract confirms on the probe.
    #[cfg(feature = "tract")]
    #[test]
    fn the_shipped_models_agree_with_tract() {
        let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
        for name in ["s-tcn.json", "b-tcn.json"] {
            let (model, _) = OnnxEnergyModel::load(&models.join(name)).unwrap();
            assert!(model.info().runtime.starts_with("native-"), "{name}");
            let (tract, _) =
                OnnxEnergyModel::load_with(&models.join(name), Runtime::Tract).unwrap();
            let seq = random_sequence(700, 9);
            let a = model.predict_power_w(std::slice::from_ref(&seq)).unwrap();
            let b = tract.predict_power_w(std::slice::from_ref(&seq)).unwrap();
            assert!(worst_relative(&a[0], &b[0]) <= NATIVE_TOLERANCE, "{name}");
        }
    }
}
