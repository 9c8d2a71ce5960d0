//! How an energy model fitted on one airframe answers for another total mass.
//!
//! The Matrice 100 flights flew one airframe (3.71 kg with its battery) with payloads of 0, 0.25
//! and 0.5 kg, so the models learned power against the payload, which is total mass less the
//! airframe's. Two steps make them consistent in total mass:
//! 1. **Within the trained span, the model itself.** A request's total mass (its airframe's mass
//!    plus its payload) is put to the model as the payload that gives the same total on the
//!    fitted airframe: a 4.0 kg airframe without payload is the 3.71 kg one carrying 0.29 kg.
//!    Assumption: extra airframe mass acts as payload does, dead weight hung at the centre (its
//!    drag and inertia differences are not in the data).
//! 2. **Outside it, physics from the nearest trained mass.** The model answers at the nearest
//!    trained total, and each step's power is scaled by the ratio the Liu (2017) model, fitted on
//!    the same training flights, gives between the two masses at that step's airspeed, vertical
//!    speed and pitch: induced and profile power follow the thrust (about mass^1.5 in hover),
//!    parasitic power does not. Energy then rises with mass whatever side of the span it lies,
//!    and the envelope ([`crate::vehicle::envelope`]) bounds how far this is trusted.

use super::{FeatureRow, FeatureSequence, LiuParams};

/// The Liu fit the scaling uses: the shipped baseline, fitted on the training flights.
const LIU_JSON: &str = include_str!("../../models/liu.json");

/// The total-mass mapping of one vehicle's energy models.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassScaling {
    /// The airframe (with battery, without payload) the models were fitted on, kg.
    pub fitted_airframe_kg: f64,
    /// The payloads of the training flights, kg: the model is trusted between them.
    pub trained_payload_kg: (f64, f64),
    /// Physics for the ratio between masses.
    pub physics: LiuParams,
}

impl MassScaling {
    /// The Matrice 100's: 3.71 kg airframe, payloads 0 to 0.5 kg, the shipped Liu fit.
    pub fn m100() -> Self {
        static M100: std::sync::OnceLock<MassScaling> = std::sync::OnceLock::new();
        *M100.get_or_init(|| {
            let liu = liu_params(LIU_JSON).expect("models/liu.json is valid");
            Self::of(crate::vehicle::envelope::m100(), liu)
        })
    }

    /// A vehicle's: the airframe and payloads of its envelope, the physics of its own Liu fit.
    pub fn of(envelope: &crate::vehicle::envelope::Envelope, physics: LiuParams) -> Self {
        MassScaling {
            fitted_airframe_kg: envelope.mass_kg,
            trained_payload_kg: envelope.payload_kg,
            physics,
        }
    }

    /// The payload to put to the model for `total_kg`: the fitted airframe's payload for that
    /// total, within the trained span.
    pub fn model_payload_kg(&self, total_kg: f64) -> f64 {
        let (lo, hi) = self.trained_payload_kg;
        (total_kg - self.fitted_airframe_kg).clamp(lo, hi)
    }

    /// The model's input sequence `seq` (at [`Self::model_payload_kg`]) and its power output,
    /// scaled in place to `total_kg` where that lies outside the trained span.
    pub fn scale_power(&self, seq: &FeatureSequence, total_kg: f64, power_w: &mut [f32]) {
        self.scale_rows(&seq.rows, total_kg, power_w);
    }

    /// [`Self::scale_power`] for the power at `rows`, wherever they lie in their sequence (the
    /// scaling is pointwise in time).
    pub fn scale_rows(&self, rows: &[FeatureRow], total_kg: f64, power_w: &mut [f32]) {
        let model_payload = self.model_payload_kg(total_kg);
        let payload = total_kg - self.physics.mass_kg;
        let at_model = model_payload + self.fitted_airframe_kg - self.physics.mass_kg;
        if payload == at_model {
            return;
        }
        for (p, r) in power_w.iter_mut().zip(rows) {
            let ratio =
                self.physics.power_of_row(r, payload) / self.physics.power_of_row(r, at_model);
            *p = (*p as f64 * ratio) as f32;
        }
    }
}

/// The parameters of a Liu manifest (`models/liu.json`'s layout).
pub fn liu_params(manifest_json: &str) -> Result<LiuParams, serde_json::Error> {
    #[derive(serde::Deserialize)]
    struct Manifest {
        params: LiuParams,
    }
    serde_json::from_str::<Manifest>(manifest_json).map(|m| m.params)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::FeatureRow;

    fn hover_and_cruise() -> FeatureSequence {
        let row = |v: f32, aoa: f32| FeatureRow {
            airspeed_mps: v,
            airspeed_x_mps: v,
            airspeed_y_mps: 0.0,
            vertspd_mps: 0.0,
            aoa_rad: aoa,
        };
        FeatureSequence {
            rows: vec![row(0.0, 0.0), row(10.0, -0.15)],
            density_kgpm3: 1.2,
            payload_kg: 0.0,
        }
    }

    /// Inside the span the model's own answer stands (a heavier airframe is a payload); outside
    /// it hover power follows mass^1.5, as momentum theory says, and cruise power grows too (the
    /// Liu fit's body lift carries a fixed share of the weight, so the rotors' share grows
    /// faster than the mass, while parasitic power stays).
    #[test]
    fn total_mass_maps_to_the_payload_inside_and_scales_outside() {
        let m = MassScaling::m100();
        assert!((m.model_payload_kg(4.0) - 0.29).abs() < 1e-12);
        assert_eq!(m.model_payload_kg(3.3), 0.0);
        assert_eq!(m.model_payload_kg(5.0), 0.5);
        let seq = hover_and_cruise();
        let mut inside = [300.0_f32, 280.0];
        m.scale_power(&seq, 4.0, &mut inside);
        assert_eq!(inside, [300.0, 280.0]);

        let heavier = 4.21 * 1.2;
        let mut p = [300.0_f32, 280.0];
        m.scale_power(&seq, heavier, &mut p);
        let (hover, cruise) = (p[0] as f64 / 300.0, p[1] as f64 / 280.0);
        assert!((hover - 1.2_f64.powf(1.5)).abs() < 1e-3, "{hover}");
        assert!(
            cruise > 1.2 && cruise < 1.2_f64.powi(2),
            "{cruise} against {hover}"
        );

        let mut lighter = [300.0_f32, 280.0];
        m.scale_power(&seq, 3.71 * 0.9, &mut lighter);
        assert!((lighter[0] as f64 / 300.0 - 0.9_f64.powf(1.5)).abs() < 1e-3);
    }
}
