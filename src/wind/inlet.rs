use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

/// One inlet condition: the wind at the site's reference height far upstream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InletCondition {
    /// Compass bearing the wind blows from, degrees.
    pub direction_from_deg: f64,
    /// Speed, m/s (>= 0).
    pub speed_mps: f64,
}

/// Invalid inlet distribution parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InletError {
    #[error(
        "inlet direction mean {mean_deg} deg must be in [-360, 360] and std {std_deg} deg in [0, 360]"
    )]
    BadDirection { mean_deg: f64, std_deg: f64 },
    #[error("inlet speed mean {mean_mps} m/s and std {std_mps} m/s must be in [0, 100]")]
    BadSpeed { mean_mps: f64, std_mps: f64 },
    #[error("wind mixture: {0}")]
    BadMixture(String),
    #[error("mixture component {index}: the weight must be finite and > 0")]
    BadWeight { index: usize },
}

/// One component of the inlet distribution: direction ~ N(mean, std) (wrapped), speed ~
/// N(mean, std) truncated at zero (rejection sampling; with `mean >= 0` each draw is accepted
/// with probability at least one half).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InletNormal {
    direction_mean_deg: f64,
    direction_std_deg: f64,
    speed_mean_mps: f64,
    speed_std_mps: f64,
}

impl InletNormal {
    /// Largest inlet speed mean or std accepted, m/s (beyond any flyable wind; 1e308 used to
    /// be accepted).
    pub const MAX_SPEED_MPS: f64 = 100.0;

    /// Validates the four parameters: a bearing in [-360, 360] deg with a std of at most 360
    /// (beyond that the direction is uniform anyway), speeds within [`Self::MAX_SPEED_MPS`].
    pub fn new(
        direction_mean_deg: f64,
        direction_std_deg: f64,
        speed_mean_mps: f64,
        speed_std_mps: f64,
    ) -> Result<Self, InletError> {
        if !((-360.0..=360.0).contains(&direction_mean_deg)
            && (0.0..=360.0).contains(&direction_std_deg))
        {
            return Err(InletError::BadDirection {
                mean_deg: direction_mean_deg,
                std_deg: direction_std_deg,
            });
        }
        if !((0.0..=Self::MAX_SPEED_MPS).contains(&speed_mean_mps)
            && (0.0..=Self::MAX_SPEED_MPS).contains(&speed_std_mps))
        {
            return Err(InletError::BadSpeed {
                mean_mps: speed_mean_mps,
                std_mps: speed_std_mps,
            });
        }
        Ok(Self {
            direction_mean_deg,
            direction_std_deg,
            speed_mean_mps,
            speed_std_mps,
        })
    }

    fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> InletCondition {
        let z: f64 = StandardNormal.sample(rng);
        let direction_from_deg =
            crate::math::wrap_deg_360(self.direction_mean_deg + self.direction_std_deg * z);
        let speed_mps = loop {
            let z: f64 = StandardNormal.sample(rng);
            let s = self.speed_mean_mps + self.speed_std_mps * z;
            if s >= 0.0 {
                break s;
            }
        };
        InletCondition {
            direction_from_deg,
            speed_mps,
        }
    }
}

/// Per-run distribution of the inlet: one [`InletNormal`], or a weighted mixture of them (a
/// wind climatology: a year of data as prevailing regimes, or a wind rose with one component
/// per bin).
#[derive(Debug, Clone, PartialEq)]
pub struct InletDistribution {
    components: Vec<InletNormal>,
    /// Cumulative normalised weights; the last is 1.
    cumulative: Vec<f64>,
}

/// Most components of a mixture (a 36-direction x 20-speed wind rose fits).
pub const MAX_MIXTURE_COMPONENTS: usize = 1000;

impl InletDistribution {
    /// One normal component.
    pub fn new(
        direction_mean_deg: f64,
        direction_std_deg: f64,
        speed_mean_mps: f64,
        speed_std_mps: f64,
    ) -> Result<Self, InletError> {
        let c = InletNormal::new(
            direction_mean_deg,
            direction_std_deg,
            speed_mean_mps,
            speed_std_mps,
        )?;
        Ok(Self {
            components: vec![c],
            cumulative: vec![1.0],
        })
    }

    /// A mixture of `(weight, component)`; weights need not sum to one.
    pub fn mixture(parts: &[(f64, InletNormal)]) -> Result<Self, InletError> {
        if parts.is_empty() || parts.len() > MAX_MIXTURE_COMPONENTS {
            return Err(InletError::BadMixture(format!(
                "{} components; 1 to {MAX_MIXTURE_COMPONENTS} are needed",
                parts.len()
            )));
        }
        if let Some(i) = parts.iter().position(|(w, _)| !(w.is_finite() && *w > 0.0)) {
            return Err(InletError::BadWeight { index: i });
        }
        let total: f64 = parts.iter().map(|(w, _)| w).sum();
        let mut acc = 0.0;
        let mut cumulative: Vec<f64> = parts
            .iter()
            .map(|(w, _)| {
                acc += w / total;
                acc
            })
            .collect();
        *cumulative.last_mut().expect("non-empty") = 1.0;
        Ok(Self {
            components: parts.iter().map(|(_, c)| *c).collect(),
            cumulative,
        })
    }

    /// This single-component distribution with its speed mean at `mps` (direction and spreads
    /// kept); a mixture has no one mean to move.
    pub fn with_speed_mean_mps(&self, mps: f64) -> Result<Self, InletError> {
        let [c] = self.components.as_slice() else {
            return Err(InletError::BadMixture(
                "a mixture has no single speed mean to change".into(),
            ));
        };
        let moved = InletNormal::new(
            c.direction_mean_deg,
            c.direction_std_deg,
            mps,
            c.speed_std_mps,
        )?;
        Ok(Self {
            components: vec![moved],
            cumulative: vec![1.0],
        })
    }

    /// A fixed inlet (zero spread).
    pub fn fixed(direction_from_deg: f64, speed_mps: f64) -> Result<Self, InletError> {
        Self::new(direction_from_deg, 0.0, speed_mps, 0.0)
    }

    /// Mean of the components' speed means, m/s (weighted).
    pub fn speed_mean_mps(&self) -> f64 {
        let mut prev = 0.0;
        self.components
            .iter()
            .zip(&self.cumulative)
            .map(|(c, &cum)| {
                let w = cum - prev;
                prev = cum;
                w * c.speed_mean_mps
            })
            .sum()
    }

    /// The largest component speed mean, m/s.
    pub fn max_speed_mean_mps(&self) -> f64 {
        self.components
            .iter()
            .map(|c| c.speed_mean_mps)
            .fold(0.0, f64::max)
    }

    /// Draws one inlet condition. A single component draws no mixture variate, so its stream is
    /// that of a plain normal inlet.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> InletCondition {
        let component = if self.components.len() == 1 {
            &self.components[0]
        } else {
            let u: f64 = rng.random();
            let k = self.cumulative.partition_point(|&c| c < u);
            &self.components[k.min(self.components.len() - 1)]
        };
        component.sample(rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn truncated_speed_is_never_negative_and_mean_is_shifted_up() {
        let d = InletDistribution::new(0.0, 10.0, 0.0, 1.0).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let n = 20_000;
        let mut sum = 0.0;
        for _ in 0..n {
            let c = d.sample(&mut rng);
            assert!(c.speed_mps >= 0.0);
            assert!((0.0..360.0).contains(&c.direction_from_deg));
            sum += c.speed_mps;
        }
        // Half-normal mean: sqrt(2 / pi).
        let mean = sum / n as f64;
        assert!(
            (mean - (2.0 / std::f64::consts::PI).sqrt()).abs() < 0.02,
            "mean {mean}"
        );
    }

    #[test]
    fn a_mixture_draws_each_component_by_its_weight() {
        let west = InletNormal::new(270.0, 0.0, 8.0, 0.0).unwrap();
        let east = InletNormal::new(90.0, 0.0, 2.0, 0.0).unwrap();
        let d = InletDistribution::mixture(&[(3.0, west), (1.0, east)]).unwrap();
        assert!((d.speed_mean_mps() - (0.75 * 8.0 + 0.25 * 2.0)).abs() < 1e-12);
        assert_eq!(d.max_speed_mean_mps(), 8.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let n = 20_000;
        let from_west = (0..n)
            .filter(|_| d.sample(&mut rng).direction_from_deg == 270.0)
            .count();
        assert!(
            (from_west as f64 / n as f64 - 0.75).abs() < 0.01,
            "{from_west}"
        );
        assert!(InletDistribution::mixture(&[]).is_err());
        assert_eq!(
            InletDistribution::mixture(&[(1.0, west), (f64::NAN, east)]),
            Err(InletError::BadWeight { index: 1 })
        );
    }

    #[test]
    fn one_component_keeps_the_plain_normal_stream() {
        let c = InletNormal::new(200.0, 15.0, 5.0, 2.0).unwrap();
        let single = InletDistribution::new(200.0, 15.0, 5.0, 2.0).unwrap();
        let mixture = InletDistribution::mixture(&[(0.3, c)]).unwrap();
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut b = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..100 {
            assert_eq!(single.sample(&mut a), mixture.sample(&mut b));
        }
    }

    #[test]
    fn rejects_negative_mean_speed() {
        assert!(InletDistribution::new(0.0, 1.0, -1.0, 1.0).is_err());
        assert!(InletDistribution::new(f64::NAN, 1.0, 1.0, 1.0).is_err());
        assert!(InletDistribution::new(0.0, 1.0, 1.0, -0.1).is_err());
    }
}
