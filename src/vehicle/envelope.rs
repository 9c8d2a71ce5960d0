//! What a vehicle's energy model was fitted on, and how far past it the service still answers.
//!
//! The energy models answer in total mass ([`crate::energy::MassScaling`]): the airframe's mass
//! plus the payload, trusted between the totals the training flights flew (the fitted airframe
//! with its lightest and heaviest payload) and scaled by physics outside them. Inside, the
//! answer stands; within the extrapolation band it carries a warning naming the field and the
//! amount, and its decision is at best `uncertain`; beyond the band it is refused. Leg speeds
//! and the mean wind are checked the same way against what the flights flew and met.

use super::registry::VehicleManifest;

/// The envelope of one vehicle's energy model: its manifest's (`vehicles/NAME/vehicle.json`).
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    /// The vehicle the figures are of, for messages.
    pub vehicle: String,
    /// Payloads the model was trained on, kg.
    pub payload_kg: (f64, f64),
    /// Airframe mass (with battery, without payload) the model was fitted at, kg.
    pub mass_kg: f64,
    /// Total masses answered at all (with a warning outside the trained ones), kg.
    pub total_band_kg: (f64, f64),
    /// Fastest commanded leg speed flown, and answered at all, m/s.
    pub speed_mps: (f64, f64),
    /// Strongest mean wind met, and answered at all, m/s.
    pub wind_mps: (f64, f64),
    /// Air densities flown, kg/m^3 (outside: a warning; the API's own range bounds the rest).
    pub density_kgpm3: (f64, f64),
}

impl Envelope {
    /// The envelope of a vehicle's manifest.
    pub fn of(v: &VehicleManifest) -> Self {
        let e = &v.envelope;
        Self {
            vehicle: v.title.clone(),
            payload_kg: (e.payload_kg[0], e.payload_kg[1]),
            mass_kg: e.airframe_mass_kg,
            total_band_kg: (e.total_mass_band_kg[0], e.total_mass_band_kg[1]),
            speed_mps: (e.commanded_speed_mps[1], e.commanded_speed_band_mps),
            wind_mps: (e.wind_speed_mps[1], e.wind_speed_band_mps),
            density_kgpm3: (e.air_density_kgpm3[0], e.air_density_kgpm3[1]),
        }
    }
}

/// The Matrice 100's.
pub fn m100() -> &'static Envelope {
    static M100: std::sync::OnceLock<Envelope> = std::sync::OnceLock::new();
    M100.get_or_init(|| Envelope::of(super::registry::m100()))
}

/// Where a value lies against the envelope.
#[derive(Debug, Clone, PartialEq)]
pub enum Fit {
    Inside,
    /// Within the band: the warning to give.
    Extrapolated(String),
    /// Beyond the band: why it is refused.
    Beyond(String),
}

/// Which of the two masses took a total outside the envelope, for the field to name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Culprit {
    Payload,
    Airframe,
}

impl Envelope {
    /// The totals the training flights flew, kg.
    pub fn trained_total_kg(&self) -> (f64, f64) {
        (
            self.mass_kg + self.payload_kg.0,
            self.mass_kg + self.payload_kg.1,
        )
    }

    /// The heaviest payload `airframe_kg` carries within the trained totals, kg (may be below 0).
    pub fn heaviest_trained_payload_kg(&self, airframe_kg: f64) -> f64 {
        self.trained_total_kg().1 - airframe_kg
    }

    /// The heaviest payload `airframe_kg` carries within the band, kg (may be below 0).
    pub fn heaviest_answered_payload_kg(&self, airframe_kg: f64) -> f64 {
        self.total_band_kg.1 - airframe_kg
    }

    /// An airframe (with battery, without payload) carrying a payload: where its total lies, and
    /// which mass to name. The airframe is named where the fitted airframe with this payload
    /// would have fitted better.
    pub fn load(&self, airframe_kg: f64, payload_kg: f64) -> (Fit, Culprit) {
        let fit = self.total(airframe_kg, payload_kg);
        let as_fitted = self.total(self.mass_kg, payload_kg);
        let better = match fit {
            Fit::Inside => false,
            Fit::Extrapolated(_) => as_fitted == Fit::Inside,
            Fit::Beyond(_) => !matches!(as_fitted, Fit::Beyond(_)),
        };
        let culprit = if airframe_kg != self.mass_kg && better {
            Culprit::Airframe
        } else {
            Culprit::Payload
        };
        (fit, culprit)
    }

    fn total(&self, airframe_kg: f64, payload_kg: f64) -> Fit {
        let total = airframe_kg + payload_kg;
        let (lo, hi) = self.trained_total_kg();
        let (band_lo, band_hi) = self.total_band_kg;
        let what = format!(
            "a total mass of {} kg ({airframe_kg} kg airframe, {payload_kg} kg payload)",
            round_g(total)
        );
        if (lo..=hi).contains(&total) {
            Fit::Inside
        } else if (band_lo..=band_hi).contains(&total) {
            let (off, side, edge) = if total > hi {
                (total - hi, "above the heaviest", hi)
            } else {
                (lo - total, "below the lightest", lo)
            };
            Fit::Extrapolated(format!(
                "{what} is {off:.2} kg {side} the {} energy model was trained on ({} kg): its power there is scaled from the trained mass by the Liu model, an extrapolation, so the decision is at best uncertain",
                self.vehicle,
                round_g(edge)
            ))
        } else {
            Fit::Beyond(format!(
                "{what} is beyond what the {} energy model answers for: trained on {} to {} kg in total ({} kg airframe, {} to {} kg payload), extrapolated from {band_lo} to {band_hi} kg",
                self.vehicle,
                round_g(lo),
                round_g(hi),
                self.mass_kg,
                self.payload_kg.0,
                self.payload_kg.1
            ))
        }
    }
}

impl Envelope {
    /// A commanded leg speed, m/s.
    pub fn speed(&self, mps: f64) -> Fit {
        self.above(
            "leg speed",
            "m/s",
            "fastest commanded speed its flights flew",
            mps,
            self.speed_mps,
        )
    }

    /// A mean wind speed, m/s.
    pub fn wind(&self, mps: f64) -> Fit {
        self.above(
            "mean wind",
            "m/s",
            "strongest mean wind its flights met",
            mps,
            self.wind_mps,
        )
    }

    /// An air density, kg/m^3: the models take it as an input, seen only over the flights'
    /// days, so a density outside them is answered with a warning (never refused here: the
    /// request's own range check bounds it).
    pub fn density(&self, kgpm3: f64) -> Fit {
        let (lo, hi) = self.density_kgpm3;
        if (lo..=hi).contains(&kgpm3) {
            Fit::Inside
        } else {
            Fit::Extrapolated(format!(
                "{kgpm3} kg/m^3 lies outside the air densities of the days the {} energy model was trained on ({lo} to {hi} kg/m^3), an input it takes: an extrapolation, so the decision is at best uncertain",
                self.vehicle
            ))
        }
    }

    fn above(
        &self,
        what: &str,
        unit: &str,
        edge_is: &str,
        x: f64,
        (edge, band): (f64, f64),
    ) -> Fit {
        if x <= edge {
            Fit::Inside
        } else if x <= band {
            Fit::Extrapolated(format!(
                "a {what} of {x} {unit} is {:.2} {unit} above the {edge_is} ({edge} {unit}), on which the {} energy model was trained and validated: an extrapolation, so the decision is at best uncertain",
                x - edge,
                self.vehicle
            ))
        } else {
            Fit::Beyond(format!(
                "a {what} of {x} {unit} is beyond what the {} energy model answers for: its flights went up to {edge} {unit}, extrapolated up to {band} {unit}",
                self.vehicle
            ))
        }
    }
}

/// `kg` without the float noise of a sum (4.21, not 4.210000000000001).
fn round_g(kg: f64) -> f64 {
    (kg * 1e6).round() / 1e6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_m100_envelope_answers_refuses_and_warns_in_total_mass() {
        let e = m100();
        let m = e.mass_kg;
        assert_eq!(e.load(m, 0.0), (Fit::Inside, Culprit::Payload));
        assert_eq!(e.load(m, 0.5), (Fit::Inside, Culprit::Payload));
        // A heavier airframe without payload is the fitted one with a payload.
        assert_eq!(e.load(4.0, 0.0).0, Fit::Inside);
        let (fit, who) = e.load(m, 1.0);
        assert!(
            matches!(fit, Fit::Extrapolated(w) if w.contains("0.50 kg above the heaviest") && w.contains("(4.21 kg)"))
        );
        assert_eq!(who, Culprit::Payload);
        assert!(
            matches!(e.load(m, 5.0), (Fit::Beyond(w), Culprit::Payload) if w.contains("from 3.21 to 4.71 kg"))
        );
        assert!(
            matches!(e.load(3.3, 0.0), (Fit::Extrapolated(w), Culprit::Airframe) if w.contains("below the lightest"))
        );
        assert!(matches!(
            e.load(4.0, 0.5),
            (Fit::Extrapolated(_), Culprit::Airframe)
        ));
        for kg in [2.0, 6.0, 10.0] {
            assert!(
                matches!(e.load(kg, 0.0), (Fit::Beyond(_), Culprit::Airframe)),
                "{kg}"
            );
        }
        assert!((e.heaviest_trained_payload_kg(4.0) - 0.21).abs() < 1e-12);
        assert!((e.heaviest_answered_payload_kg(m) - 1.0).abs() < 1e-12);
        assert_eq!(e.speed(12.0), Fit::Inside);
        assert!(
            matches!(e.speed(15.0), Fit::Extrapolated(w) if w.contains("3.00 m/s above") && w.contains("(12 m/s)"))
        );
        assert!(matches!(e.speed(18.5), Fit::Beyond(w) if w.contains("up to 18 m/s")));
        assert_eq!(e.wind(9.0), Fit::Inside);
        assert!(matches!(e.wind(12.0), Fit::Extrapolated(_)));
        assert!(matches!(e.wind(15.0), Fit::Beyond(_)));
        assert_eq!(e.density(1.225), Fit::Inside);
        assert!(matches!(e.density(1.0), Fit::Extrapolated(w) if w.contains("1.164 to 1.254")));
    }
}
