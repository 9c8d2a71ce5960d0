//! The analytical multirotor power model of Liu, Sengupta and Kurzhanskiy, "A power consumption
//! model for multi-rotor small unmanned aircraft systems", ICUAS 2017, in the 5-parameter form
//! the CVaR paper uses as its baseline:
//!
//! `T = sqrt((W - c5 (V cos a)^2)^2 + (c4 V^2)^2)` (thrust: weight less body lift, plus drag),
//! `P = k1 T (vz/2 + sqrt((vz/2)^2 + T / k2^2)) + c2 T^1.5 + c4 V^3`
//! (induced + profile + parasitic), with `W = (m + payload) g`, V = `airspeed`, vz = `vertspd`,
//! a = `aoa`. Air density is folded into the fitted constants (as in the paper).

use super::{EnergyError, EnergyModel, FeatureRow, FeatureSequence, ModelInfo};
use nalgebra::{SMatrix, SVector};

/// Gravity used by the model's weight term, m/s^2 (the value the published fit used).
const G_MPS2: f64 = 9.81;

/// The five fitted parameters and the vehicle mass they were fitted for.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LiuParams {
    /// Induced-power factor, dimensionless.
    pub k1: f64,
    /// Disk-area factor, sqrt(kg/m).
    pub k2: f64,
    /// Profile-power factor, sqrt(m/kg).
    pub c2: f64,
    /// Drag factor, kg/m.
    pub c4: f64,
    /// Body-lift factor, kg/m.
    pub c5: f64,
    /// Vehicle mass without payload, kg.
    pub mass_kg: f64,
}

impl LiuParams {
    fn to_array(self) -> [f64; 5] {
        [self.k1, self.k2, self.c2, self.c4, self.c5]
    }

    fn with_array(self, a: [f64; 5]) -> Self {
        Self {
            k1: a[0],
            k2: a[1],
            c2: a[2],
            c4: a[3],
            c5: a[4],
            ..self
        }
    }

    /// Power, W, at airspeed `v_mps`, vertical speed `vz_mps`, angle `aoa_rad`, payload kg.
    #[inline]
    pub fn power_w(&self, v_mps: f64, vz_mps: f64, aoa_rad: f64, payload_kg: f64) -> f64 {
        let w = (self.mass_kg + payload_kg) * G_MPS2;
        let vc = v_mps * aoa_rad.cos();
        let t = ((w - self.c5 * vc * vc).powi(2) + (self.c4 * v_mps * v_mps).powi(2)).sqrt();
        let half_vz = 0.5 * vz_mps;
        let induced =
            self.k1 * t * (half_vz + (half_vz * half_vz + t / (self.k2 * self.k2)).sqrt());
        induced + self.c2 * t.powf(1.5) + self.c4 * v_mps.powi(3)
    }

    /// Power for one feature row.
    pub fn power_of_row(&self, r: &FeatureRow, payload_kg: f64) -> f64 {
        self.power_w(
            r.airspeed_mps as f64,
            r.vertspd_mps as f64,
            r.aoa_rad as f64,
            payload_kg,
        )
    }
}

/// One training observation for the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiuSample {
    pub row: FeatureRow,
    pub payload_kg: f64,
    pub power_w: f64,
}

/// Least-squares fit of the five parameters: Levenberg-Marquardt on their logarithms (which
/// keeps them positive and both square roots real) from several starts (Liu's IRIS+ values, a
/// physical Matrice 100 guess, and a low-induced-loss guess); the lowest cost wins.
pub fn fit_liu(samples: &[LiuSample], mass_kg: f64) -> LiuParams {
    let starts = [
        [0.8554, 0.3051, 0.3177, 0.0296, 0.0279],
        [1.0, 0.96, 0.5, 0.0975, 0.01],
        [1.0, 10.0, 2.0, 0.05, 0.05],
    ];
    let template = LiuParams {
        k1: 1.0,
        k2: 1.0,
        c2: 1.0,
        c4: 1.0,
        c5: 1.0,
        mass_kg,
    };
    starts
        .iter()
        .map(|s| levenberg_marquardt(samples, template.with_array(*s)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(p, _)| p)
        .expect("at least one start")
}

fn cost(samples: &[LiuSample], p: &LiuParams) -> f64 {
    samples
        .iter()
        .map(|s| (p.power_of_row(&s.row, s.payload_kg) - s.power_w).powi(2))
        .sum()
}

/// One LM run from `start`; returns the parameters and their cost.
fn levenberg_marquardt(samples: &[LiuSample], start: LiuParams) -> (LiuParams, f64) {
    let mut x = SVector::<f64, 5>::from(start.to_array().map(f64::ln));
    let params = |x: &SVector<f64, 5>| {
        start.with_array([x[0].exp(), x[1].exp(), x[2].exp(), x[3].exp(), x[4].exp()])
    };
    let mut mu = 1e-3;
    let mut c = cost(samples, &params(&x));
    for _ in 0..500 {
        let (jtj, jtr) = normal_equations(samples, &x, &params);
        let mut improved = false;
        for _ in 0..30 {
            let mut a = jtj;
            for i in 0..5 {
                a[(i, i)] += mu * jtj[(i, i)].max(1e-12);
            }
            let Some(step) = a.lu().solve(&(-jtr)) else {
                break;
            };
            let xn = x + step;
            let cn = cost(samples, &params(&xn));
            if cn < c {
                improved = (c - cn) > 1e-12 * c;
                x = xn;
                c = cn;
                mu = (mu * 0.3).max(1e-12);
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (params(&x), c)
}

/// `J^T J` and `J^T r` of the residuals in log-parameter space (central differences).
fn normal_equations(
    samples: &[LiuSample],
    x: &SVector<f64, 5>,
    params: &impl Fn(&SVector<f64, 5>) -> LiuParams,
) -> (SMatrix<f64, 5, 5>, SVector<f64, 5>) {
    let h = 1e-6;
    let p0 = params(x);
    let shifted: Vec<(LiuParams, LiuParams)> = (0..5)
        .map(|i| {
            let mut up = *x;
            let mut dn = *x;
            up[i] += h;
            dn[i] -= h;
            (params(&up), params(&dn))
        })
        .collect();
    let mut jtj = SMatrix::<f64, 5, 5>::zeros();
    let mut jtr = SVector::<f64, 5>::zeros();
    for s in samples {
        let r = p0.power_of_row(&s.row, s.payload_kg) - s.power_w;
        let j = SVector::<f64, 5>::from_fn(|i, _| {
            let (u, d) = &shifted[i];
            (u.power_of_row(&s.row, s.payload_kg) - d.power_of_row(&s.row, s.payload_kg))
                / (2.0 * h)
        });
        jtj += j * j.transpose();
        jtr += j * r;
    }
    (jtj, jtr)
}

/// The Liu model as an [`EnergyModel`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LiuModel {
    pub info: ModelInfo,
    pub params: LiuParams,
}

impl EnergyModel for LiuModel {
    fn info(&self) -> &ModelInfo {
        &self.info
    }

    fn predict_power_w(&self, batch: &[FeatureSequence]) -> Result<Vec<Vec<f32>>, EnergyError> {
        Ok(batch
            .iter()
            .map(|seq| {
                let payload = seq.payload_kg as f64;
                seq.rows
                    .iter()
                    .map(|r| self.params.power_of_row(r, payload) as f32)
                    .collect()
            })
            .collect())
    }

    fn stream(&self) -> Box<dyn super::PowerStream + '_> {
        Box::new(LiuStream(self.params))
    }
}

/// Liu's power is pointwise in time: a stream needs nothing of the rows before.
struct LiuStream(LiuParams);

impl super::PowerStream for LiuStream {
    fn start(&mut self, _density_kgpm3: f32) {}

    fn advance(
        &mut self,
        rows: &[FeatureRow],
        parts: &[super::StreamPart],
    ) -> Result<Vec<Vec<f32>>, EnergyError> {
        Ok(parts
            .iter()
            .map(|p| {
                let payload = p.payload_kg as f64;
                rows[p.rows.clone()]
                    .iter()
                    .map(|r| self.0.power_of_row(r, payload) as f32)
                    .collect()
            })
            .collect())
    }

    fn block_rows(&self) -> usize {
        1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Values computed independently (NumPy) for a reference parameter set.
    #[test]
    fn matches_independent_computation() {
        let p = LiuParams {
            k1: 1.00864157,
            k2: 9.13956735,
            c2: 2.08760462,
            c4: 0.04542532,
            c5: 0.05942295,
            mass_kg: 3.71,
        };
        assert_relative_eq!(p.power_w(0.0, 0.0, 0.0, 0.0), 482.5975, max_relative = 1e-6);
        assert_relative_eq!(
            p.power_w(10.0, 0.0, 0.1, 0.0),
            422.0145,
            max_relative = 1e-6
        );
        assert_relative_eq!(
            p.power_w(5.0, 3.0, -0.05, 0.25),
            601.3210,
            max_relative = 1e-6
        );
        assert_relative_eq!(
            p.power_w(12.0, -2.0, 0.2, 0.5),
            493.5766,
            max_relative = 1e-6
        );
    }

    /// The fit recovers known parameters from noise-free synthetic observations.
    #[test]
    fn fit_recovers_parameters_of_synthetic_data() {
        let truth = LiuParams {
            k1: 1.1,
            k2: 5.0,
            c2: 1.9,
            c4: 0.05,
            c5: 0.04,
            mass_kg: 3.71,
        };
        let mut samples = Vec::new();
        for i in 0..400 {
            let v = (i % 20) as f64 * 0.7;
            let vz = ((i / 20) % 7) as f64 - 3.0;
            let aoa = -0.02 * v;
            let payload = [0.0, 0.25, 0.5][i % 3];
            let row = FeatureRow {
                airspeed_mps: v as f32,
                vertspd_mps: vz as f32,
                aoa_rad: aoa as f32,
                ..Default::default()
            };
            samples.push(LiuSample {
                row,
                payload_kg: payload,
                power_w: truth.power_of_row(&row, payload),
            });
        }
        let fit = fit_liu(&samples, 3.71);
        for s in &samples {
            assert_relative_eq!(
                fit.power_of_row(&s.row, s.payload_kg),
                s.power_w,
                max_relative = 1e-3
            );
        }
    }
}
