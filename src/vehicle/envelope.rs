//! What a vehicle's energy model was fitted on, and how far past it the service still answers.
//!
//! The energy models take the payload but not the airframe's mass (the Matrice 100 flights all
//! flew one airframe), so a `vehicle.mass_kg` other than the fitted one changes the simulated
//! dynamics but not the predicted power: a heavier airframe would come out cheaper. Inside the
//! envelope the answer stands; within the extrapolation band it carries a warning naming the
//! field and the amount, and its decision is at best `uncertain`; beyond the band it is refused.

/// The envelope of one vehicle's energy model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// The vehicle the figures are of, for messages.
    pub vehicle: &'static str,
    /// Payloads the model was trained on, kg.
    pub payload_kg: (f64, f64),
    /// Heaviest payload answered at all (with a warning above `payload_kg.1`), kg.
    pub payload_band_kg: f64,
    /// Airframe mass (with battery, without payload) the model was fitted at, kg.
    pub mass_kg: f64,
    /// Mass either side of `mass_kg` answered (with a warning), kg.
    pub mass_band_kg: f64,
}

/// The Matrice 100's: payloads 0, 0.25 and 0.5 kg in the flights (`m100-energy` README), a band
/// of as much again (up to 1.0 kg); the airframe at the data set's 3.71 kg, a band of the
/// trained payload span either way.
pub const M100: Envelope = Envelope {
    vehicle: "Matrice 100",
    payload_kg: (0.0, 0.5),
    payload_band_kg: 1.0,
    mass_kg: 3.71,
    mass_band_kg: 0.5,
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

impl Envelope {
    /// A payload, kg.
    pub fn payload(&self, kg: f64) -> Fit {
        let (lo, hi) = self.payload_kg;
        if kg <= hi && kg >= lo {
            Fit::Inside
        } else if kg <= self.payload_band_kg {
            Fit::Extrapolated(format!(
                "{kg} kg is {:.2} kg above the heaviest payload the {} energy model was trained on ({hi} kg): an extrapolation, so the decision is at best uncertain",
                kg - hi,
                self.vehicle
            ))
        } else {
            Fit::Beyond(format!(
                "{kg} kg is beyond what the {} energy model answers for: trained on {lo} to {hi} kg, extrapolated up to {} kg",
                self.vehicle, self.payload_band_kg
            ))
        }
    }

    /// An airframe mass (with battery, without payload), kg.
    pub fn mass(&self, kg: f64) -> Fit {
        let off = kg - self.mass_kg;
        if off == 0.0 {
            Fit::Inside
        } else if off.abs() <= self.mass_band_kg {
            Fit::Extrapolated(format!(
                "{kg} kg is {:.2} kg {} the {} kg the {} energy model was fitted at, and the model does not see the airframe's mass (only the dynamics do): the decision is at best uncertain",
                off.abs(),
                if off > 0.0 { "above" } else { "below" },
                self.mass_kg,
                self.vehicle
            ))
        } else {
            Fit::Beyond(format!(
                "{kg} kg: the {} energy model was fitted at {} kg and does not see the airframe's mass, so it would predict the {} kg airframe's power for this one (a heavier airframe coming out cheaper); at most {} kg either way is answered, with a warning",
                self.vehicle, self.mass_kg, self.mass_kg, self.mass_band_kg
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_m100_envelope_answers_refuses_and_warns() {
        assert_eq!(M100.payload(0.0), Fit::Inside);
        assert_eq!(M100.payload(0.5), Fit::Inside);
        assert!(matches!(M100.payload(1.0), Fit::Extrapolated(w) if w.contains("0.50 kg above")));
        assert!(matches!(M100.payload(5.0), Fit::Beyond(w) if w.contains("up to 1 kg")));
        assert_eq!(M100.mass(3.71), Fit::Inside);
        assert!(matches!(M100.mass(4.0), Fit::Extrapolated(w) if w.contains("0.29 kg above")));
        assert!(matches!(M100.mass(3.3), Fit::Extrapolated(w) if w.contains("below")));
        for kg in [2.0, 6.0, 10.0] {
            assert!(matches!(M100.mass(kg), Fit::Beyond(_)), "{kg}");
        }
    }
}
