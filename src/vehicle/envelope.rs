//! What a vehicle's energy model was fitted on, and how far past it the service still answers.
//!
//! The energy models answer in total mass ([`crate::energy::MassScaling`]): the airframe's mass
//! plus the payload, trusted between the totals the training flights flew (the fitted airframe
//! with its lightest and heaviest payload) and scaled by physics outside them. Inside, the
//! answer stands; within the extrapolation band it carries a warning naming the field and the
//! amount, and its decision is at best `uncertain`; beyond the band it is refused.

/// The envelope of one vehicle's energy model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// The vehicle the figures are of, for messages.
    pub vehicle: &'static str,
    /// Payloads the model was trained on, kg.
    pub payload_kg: (f64, f64),
    /// Airframe mass (with battery, without payload) the model was fitted at, kg.
    pub mass_kg: f64,
    /// Total masses answered at all (with a warning outside the trained ones), kg.
    pub total_band_kg: (f64, f64),
}

/// The Matrice 100's: payloads 0, 0.25 and 0.5 kg on its 3.71 kg airframe in the flights
/// (`m100-energy` README), so totals 3.71 to 4.21 kg; a band of as much again above (a 1.0 kg
/// payload) and below.
pub const M100: Envelope = Envelope {
    vehicle: "Matrice 100",
    payload_kg: (0.0, 0.5),
    mass_kg: 3.71,
    total_band_kg: (3.21, 4.71),
};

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

/// `kg` without the float noise of a sum (4.21, not 4.210000000000001).
fn round_g(kg: f64) -> f64 {
    (kg * 1e6).round() / 1e6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_m100_envelope_answers_refuses_and_warns_in_total_mass() {
        let m = M100.mass_kg;
        assert_eq!(M100.load(m, 0.0), (Fit::Inside, Culprit::Payload));
        assert_eq!(M100.load(m, 0.5), (Fit::Inside, Culprit::Payload));
        // A heavier airframe without payload is the fitted one with a payload.
        assert_eq!(M100.load(4.0, 0.0).0, Fit::Inside);
        let (fit, who) = M100.load(m, 1.0);
        assert!(
            matches!(fit, Fit::Extrapolated(w) if w.contains("0.50 kg above the heaviest") && w.contains("(4.21 kg)"))
        );
        assert_eq!(who, Culprit::Payload);
        assert!(
            matches!(M100.load(m, 5.0), (Fit::Beyond(w), Culprit::Payload) if w.contains("from 3.21 to 4.71 kg"))
        );
        assert!(
            matches!(M100.load(3.3, 0.0), (Fit::Extrapolated(w), Culprit::Airframe) if w.contains("below the lightest"))
        );
        assert!(matches!(
            M100.load(4.0, 0.5),
            (Fit::Extrapolated(_), Culprit::Airframe)
        ));
        for kg in [2.0, 6.0, 10.0] {
            assert!(
                matches!(M100.load(kg, 0.0), (Fit::Beyond(_), Culprit::Airframe)),
                "{kg}"
            );
        }
        assert!((M100.heaviest_trained_payload_kg(4.0) - 0.21).abs() < 1e-12);
        assert!((M100.heaviest_answered_payload_kg(m) - 1.0).abs() < 1e-12);
    }
}
