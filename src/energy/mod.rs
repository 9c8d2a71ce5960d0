//! Energy models: the trait, the features they read, and energy as the integral of power.
//!
//! Every model maps a flight's feature sequence (one row per sample period) plus its static
//! context to electrical power per step. Implementations: [`LiuModel`] (Liu et al. 2017,
//! analytical, 5 fitted parameters) and the [`tcn`] models (ONNX through tract, or native).

mod features;
mod liu;
mod mass;
mod stream;
pub mod tcn;

pub use features::{FeatureRow, FeatureSequence, FlightSample, features_from_samples};
pub use liu::{LiuModel, LiuParams, LiuSample, fit_liu};
pub use mass::{MassScaling, liu_params};
pub use stream::{BufferedStream, EnergySum, PowerStream, StreamPart};

/// Failure to evaluate a model.
#[derive(Debug, thiserror::Error)]
pub enum EnergyError {
    #[error("model '{model}' failed: {reason}")]
    Inference { model: String, reason: String },
    #[error("cannot load model from {path}: {reason}")]
    Load { path: String, reason: String },
}

/// Identity of a model, as reported with every assessment.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModelInfo {
    pub name: String,
    pub version: String,
    /// Period of the feature rows the model expects, s.
    pub sample_period_s: f64,
    /// Floating-point operations per time step of inference, when known (for throughput
    /// reports against the machine's peak).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flops_per_step: Option<f64>,
    /// What executes the model where that is a choice (`native-avx512`, `tract`, ...).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub runtime: String,
}

/// A power model over feature sequences. Implementations are shared across rayon workers.
pub trait EnergyModel: Send + Sync {
    /// Name, version and sample period.
    fn info(&self) -> &ModelInfo;

    /// Electrical power (W) at every step of every sequence; output `i` has the length of
    /// `batch[i].rows`.
    fn predict_power_w(&self, batch: &[FeatureSequence]) -> Result<Vec<Vec<f32>>, EnergyError>;

    /// A stream over sequences taken a stretch at a time, one per worker (it holds buffers
    /// reused from one sequence to the next). Models that can hold their receptive field give
    /// their own; the default keeps each sequence whole ([`BufferedStream`]).
    fn stream(&self) -> Box<dyn PowerStream + '_> {
        Box::new(BufferedStream::new(self))
    }
}

/// Loads a model from its manifest: a TCN manifest (it names an `onnx_file`) or a Liu manifest.
pub fn load_model(
    manifest: &std::path::Path,
) -> Result<std::sync::Arc<dyn EnergyModel>, EnergyError> {
    let err = |reason: String| EnergyError::Load {
        path: manifest.display().to_string(),
        reason,
    };
    let text = std::fs::read_to_string(manifest).map_err(|e| err(e.to_string()))?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| err(e.to_string()))?;
    if value.get("onnx_file").is_some() {
        Ok(std::sync::Arc::new(tcn::OnnxEnergyModel::load(manifest)?.0))
    } else {
        let liu: LiuModel = serde_json::from_value(value).map_err(|e| err(e.to_string()))?;
        Ok(std::sync::Arc::new(liu))
    }
}

/// Energy of a power series sampled every `dt_s`, kJ, by the trapezoid rule (second order, and
/// unlike Simpson's rule needs no even step count or special end handling).
pub fn energy_kj(power_w: &[f32], dt_s: f64) -> f64 {
    if power_w.len() < 2 {
        return 0.0;
    }
    let inner: f64 = power_w[1..power_w.len() - 1]
        .iter()
        .map(|&p| p as f64)
        .sum();
    let ends = 0.5 * (power_w[0] as f64 + power_w[power_w.len() - 1] as f64);
    (inner + ends) * dt_s / 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn trapezoid_is_exact_for_linear_power() {
        // 100 W rising to 200 W over 10 s: 1.5 kJ.
        let p: Vec<f32> = (0..=100).map(|i| 100.0 + i as f32).collect();
        assert_relative_eq!(energy_kj(&p, 0.1), 1.5, epsilon = 1e-9);
        assert_eq!(energy_kj(&[5.0], 0.1), 0.0);
    }
}
