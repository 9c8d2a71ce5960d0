use super::RiskError;

/// CVaR level nu in (0, 1): the tail holds the worst `1 - nu` of the probability mass.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct RiskLevel(f64);

impl RiskLevel {
    /// Validates `nu`; 0 and 1 are excluded because the tail would be everything or nothing.
    pub fn new(nu: f64) -> Result<Self, RiskError> {
        if nu.is_finite() && nu > 0.0 && nu < 1.0 {
            Ok(Self(nu))
        } else {
            Err(RiskError::InvalidLevel { nu })
        }
    }

    /// The level as a number.
    pub fn get(self) -> f64 {
        self.0
    }
}

impl Default for RiskLevel {
    /// nu = 0.95, as in the paper.
    fn default() -> Self {
        Self(0.95)
    }
}

/// The risk profile `G(e, b) = exp(gamma / max(b - e, lambda)) - 1` of Choudhry et al.
///
/// Risk grows smoothly as the remaining energy `b - e` shrinks and saturates at
/// `exp(gamma / lambda) - 1` once the remaining energy reaches the reserve `lambda`. All energies
/// are kJ, so gamma has units of kJ too.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiskProfile {
    battery_kj: f64,
    gamma_kj: f64,
    lambda_kj: f64,
}

impl RiskProfile {
    /// Largest usable battery energy accepted, kJ (28 kWh: far beyond any multirotor pack).
    pub const MAX_BATTERY_KJ: f64 = 100_000.0;

    /// Largest `gamma / lambda`: the worst-case risk `exp(gamma / lambda) - 1` stays below
    /// 1e260, so a CVaR over a million runs at that risk is still a finite number.
    pub const MAX_EXPONENT: f64 = 600.0;

    /// Validates the parameters; `gamma = None` picks `lambda ln 2`, which makes the risk exactly 1
    /// at the reserve. The reserve must lie below the battery (a reserve above it makes every
    /// flight the worst case) and `gamma / lambda` at most [`Self::MAX_EXPONENT`].
    pub fn new(battery_kj: f64, lambda_kj: f64, gamma_kj: Option<f64>) -> Result<Self, RiskError> {
        if !(battery_kj.is_finite() && battery_kj > 0.0 && battery_kj <= Self::MAX_BATTERY_KJ) {
            return Err(RiskError::InvalidBattery { battery_kj });
        }
        if !(lambda_kj.is_finite() && lambda_kj > 0.0 && lambda_kj < battery_kj) {
            return Err(RiskError::InvalidReserve {
                lambda_kj,
                battery_kj,
            });
        }
        let gamma_kj = gamma_kj.unwrap_or(lambda_kj * std::f64::consts::LN_2);
        if !(gamma_kj.is_finite() && gamma_kj >= 0.0 && gamma_kj / lambda_kj <= Self::MAX_EXPONENT)
        {
            return Err(RiskError::InvalidGamma {
                gamma_kj,
                max_kj: Self::MAX_EXPONENT * lambda_kj,
            });
        }
        Ok(Self {
            battery_kj,
            gamma_kj,
            lambda_kj,
        })
    }

    /// Usable battery energy b, kJ.
    pub fn battery_kj(&self) -> f64 {
        self.battery_kj
    }
    /// gamma, kJ.
    pub fn gamma_kj(&self) -> f64 {
        self.gamma_kj
    }
    /// Reserve lambda, kJ.
    pub fn lambda_kj(&self) -> f64 {
        self.lambda_kj
    }

    /// G(e, b) for a flight that used `energy_kj`.
    pub fn risk(&self, energy_kj: f64) -> f64 {
        let remaining = (self.battery_kj - energy_kj).max(self.lambda_kj);
        (self.gamma_kj / remaining).exp_m1()
    }

    /// The saturated risk `exp(gamma / lambda) - 1`: the value of a run that reached the reserve,
    /// and the value given to a failed run.
    pub fn max_risk(&self) -> f64 {
        (self.gamma_kj / self.lambda_kj).exp_m1()
    }

    /// The energy whose risk is `risk`, kJ: the inverse of [`Self::risk`] where it rises (from
    /// about zero risk up to [`Self::max_risk`] at `battery - lambda`). A risk-limit margin
    /// taken in it is about linear in payload and wind, where the risk itself is exponential.
    pub fn energy_at_risk_kj(&self, risk: f64) -> f64 {
        let r = risk.max(1e-12).min(self.max_risk());
        self.battery_kj - self.gamma_kj / r.ln_1p()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn energy_at_risk_inverts_the_risk() {
        let p = RiskProfile::new(120.0, 10.0, Some(15.0)).unwrap();
        for e in [0.0, 40.0, 95.0, 109.9] {
            assert_relative_eq!(p.energy_at_risk_kj(p.risk(e)), e, epsilon = 1e-9);
        }
        // Past the reserve the risk saturates: its energy is battery - lambda.
        assert_relative_eq!(p.energy_at_risk_kj(p.risk(115.0)), 110.0, epsilon = 1e-9);
        assert!(p.energy_at_risk_kj(0.0).is_finite());
    }

    #[test]
    fn default_gamma_gives_unit_risk_at_reserve() {
        let p = RiskProfile::new(40.0, 10.0, None).unwrap();
        assert_relative_eq!(p.risk(30.0), 1.0, epsilon = 1e-12);
        assert_relative_eq!(p.risk(39.0), 1.0, epsilon = 1e-12);
        assert_relative_eq!(p.max_risk(), 1.0, epsilon = 1e-12);
    }

    #[test]
    fn hand_computed_value() {
        // Paper's illustrative setting: gamma 6.93, lambda 10, b 40.
        let p = RiskProfile::new(40.0, 10.0, Some(6.93)).unwrap();
        assert_relative_eq!(p.risk(20.0), (6.93f64 / 20.0).exp() - 1.0, epsilon = 1e-12);
        assert_relative_eq!(p.risk(0.0), (6.93f64 / 40.0).exp() - 1.0, epsilon = 1e-12);
    }

    #[test]
    fn risk_is_monotone_in_energy() {
        let p = RiskProfile::new(369.36, 92.34, Some(64.0)).unwrap();
        let mut last = -1.0;
        for e in 0..400 {
            let r = p.risk(e as f64);
            assert!(r >= last);
            last = r;
        }
    }

    #[test]
    fn rejects_bad_parameters() {
        assert!(matches!(
            RiskProfile::new(-1.0, 1.0, None),
            Err(RiskError::InvalidBattery { .. })
        ));
        assert!(matches!(
            RiskProfile::new(1.0, 0.0, None),
            Err(RiskError::InvalidReserve { .. })
        ));
        assert!(matches!(
            RiskProfile::new(2.0, 1.0, Some(f64::NAN)),
            Err(RiskError::InvalidGamma { .. })
        ));
        assert!(RiskLevel::new(1.0).is_err());
        assert!(RiskLevel::new(0.0).is_err());
        assert!(RiskLevel::new(f64::NAN).is_err());
    }

    /// Found by fuzzing: values that were accepted and then ended as infinite risks (a 500) or
    /// meant nothing.
    #[test]
    fn rejects_parameters_whose_risk_is_not_a_number() {
        // gamma 1e6 against the default reserve: exp(1e6 / 92) overflows.
        assert!(matches!(
            RiskProfile::new(369.36, 92.34, Some(1e6)),
            Err(RiskError::InvalidGamma { .. })
        ));
        let p = RiskProfile::new(369.36, 92.34, Some(600.0 * 92.34)).unwrap();
        assert!(p.max_risk().is_finite() && (p.max_risk() * 1e6).is_finite());
        // A reserve at or above the battery: every flight would be the worst case.
        assert!(matches!(
            RiskProfile::new(369.36, 400.0, None),
            Err(RiskError::InvalidReserve { .. })
        ));
        assert!(matches!(
            RiskProfile::new(1e308, 92.34, None),
            Err(RiskError::InvalidBattery { .. })
        ));
    }
}
