//! TCN training with candle on the CPU.
//!
//! Why candle: pure Rust (no libtorch download, which this environment cannot fetch), reverse-mode
//! autodiff and AdamW, and batched matrix products backed by the `gemm` crate; burn would work
//! too but compiles a much larger tree. The causal dilated convolution with kernel 2 is written as
//! two matrix products on `[batch, time, channel]` tensors (`x[t - d] W0 + x[t] W1 + b`), which
//! is exactly the ONNX Conv with left padding `d` that the exporter writes.
//!
//! Training: random windows of [`TcnConfig::window_steps`] steps from the training flights
//! (a window not starting at the flight's start ignores its first receptive-field steps in the
//! loss, which lack history), MSE on normalised power over valid rows, AdamW, learning rate
//! halved after [`TcnConfig::lr_patience`] epochs without validation improvement, early stopping
//! on validation MAPE after [`TcnConfig::patience`] epochs. Everything random comes from one seed.

use super::data::Flight;
use super::metrics::mape_percent;
use crate::energy::tcn::{BlockWeights, ConvWeights, Normalisation, TcnWeights};
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::ops::ControlFlow;
use std::time::Instant;

/// Training settings; defaults train the paper's s-TCN.
#[derive(Debug, Clone, PartialEq)]
pub struct TcnConfig {
    /// Filters per convolution: 16 (s-TCN) or 64 (b-TCN).
    pub filters: usize,
    pub dilations: Vec<usize>,
    /// Units of the dense layer. Default 10 (the paper's).
    pub hidden: usize,
    pub seed: u64,
    pub learning_rate: f64,
    pub max_epochs: usize,
    /// Epochs without validation improvement before stopping.
    pub patience: usize,
    /// Epochs without improvement before the learning rate is halved.
    pub lr_patience: usize,
    /// Steps per training window.
    pub window_steps: usize,
    /// Windows per batch.
    pub batch_windows: usize,
}

impl Default for TcnConfig {
    fn default() -> Self {
        Self {
            filters: 16,
            dilations: vec![1, 2, 4, 8, 16],
            hidden: 10,
            seed: 42,
            learning_rate: 3e-3,
            max_epochs: 120,
            patience: 15,
            lr_patience: 5,
            window_steps: 512,
            batch_windows: 16,
        }
    }
}

/// One epoch's progress line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochReport {
    pub epoch: usize,
    pub train_loss: f64,
    pub validation_mape_percent: f64,
    pub learning_rate: f64,
    pub seconds: f64,
}

/// Error from the training framework.
#[derive(Debug, thiserror::Error)]
#[error("training failed: {0}")]
pub struct TrainError(#[from] candle_core::Error);

struct Conv {
    /// Taps: `w[0]` multiplies `x[t - d]`, `w[1]` multiplies `x[t]` (one tap for 1x1).
    w: Vec<Var>,
    b: Var,
}

struct Block {
    dilation: usize,
    c1: Conv,
    c2: Conv,
    shortcut: Option<Conv>,
}

/// The network in candle.
pub struct Net {
    blocks: Vec<Block>,
    dense_e: Var,
    dense_s: Var,
    dense_b: Var,
    out_w: Var,
    out_b: Var,
    norm: Normalisation,
}

/// A variable of normal random values with standard deviation `std`, drawn from `rng`.
pub(super) fn var(rng: &mut ChaCha8Rng, shape: &[usize], std: f64) -> candle_core::Result<Var> {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n)
        .map(|_| (std * Distribution::<f64>::sample(&StandardNormal, rng)) as f32)
        .collect();
    Var::from_tensor(&Tensor::from_vec(v, shape, &Device::Cpu)?)
}

fn conv(
    rng: &mut ChaCha8Rng,
    inputs: usize,
    outputs: usize,
    taps: usize,
) -> candle_core::Result<Conv> {
    let std = (2.0 / (inputs * taps) as f64).sqrt();
    Ok(Conv {
        w: (0..taps)
            .map(|_| var(rng, &[inputs, outputs], std))
            .collect::<Result<_, _>>()?,
        b: Var::from_tensor(&Tensor::zeros(outputs, DType::F32, &Device::Cpu)?)?,
    })
}

impl Conv {
    /// Causal convolution of `x` `[B, T, C]`.
    fn forward(&self, x: &Tensor, dilation: usize) -> candle_core::Result<Tensor> {
        let mut y = x.broadcast_matmul(self.w.last().expect("taps"))?;
        if self.w.len() == 2 {
            let t = x.dim(1)?;
            let shifted = x.pad_with_zeros(1, dilation, 0)?.narrow(1, 0, t)?;
            y = (y + shifted.broadcast_matmul(&self.w[0])?)?;
        }
        y.broadcast_add(&self.b)
    }

    fn vars(&self) -> Vec<Var> {
        let mut v = self.w.clone();
        v.push(self.b.clone());
        v
    }

    fn weights(&self) -> candle_core::Result<ConvWeights> {
        let (inputs, outputs) = self.w[0].dims2()?;
        let taps = self.w.len();
        let per_tap: Vec<Vec<Vec<f32>>> = self
            .w
            .iter()
            .map(|w| w.as_tensor().to_vec2::<f32>())
            .collect::<Result<_, _>>()?;
        let mut w = vec![0.0f32; outputs * inputs * taps];
        for o in 0..outputs {
            for i in 0..inputs {
                for (k, tap) in per_tap.iter().enumerate() {
                    w[(o * inputs + i) * taps + k] = tap[i][o];
                }
            }
        }
        Ok(ConvWeights {
            outputs,
            inputs,
            taps,
            w,
            b: self.b.as_tensor().to_vec1()?,
        })
    }
}

impl Net {
    /// A freshly initialised network (He-normal weights, zero biases) from `cfg.seed`.
    pub fn new(cfg: &TcnConfig, norm: Normalisation) -> candle_core::Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut blocks = Vec::new();
        let mut inputs = 5;
        for &d in &cfg.dilations {
            blocks.push(Block {
                dilation: d,
                c1: conv(&mut rng, inputs, cfg.filters, 2)?,
                c2: conv(&mut rng, cfg.filters, cfg.filters, 2)?,
                shortcut: if inputs != cfg.filters {
                    Some(conv(&mut rng, inputs, cfg.filters, 1)?)
                } else {
                    None
                },
            });
            inputs = cfg.filters;
        }
        let h = cfg.hidden;
        Ok(Self {
            blocks,
            dense_e: var(
                &mut rng,
                &[cfg.filters, h],
                (2.0 / (cfg.filters + 2) as f64).sqrt(),
            )?,
            dense_s: var(&mut rng, &[2, h], (2.0 / (cfg.filters + 2) as f64).sqrt())?,
            dense_b: Var::from_tensor(&Tensor::zeros(h, DType::F32, &Device::Cpu)?)?,
            out_w: var(&mut rng, &[h, 1], (1.0 / h as f64).sqrt())?,
            out_b: Var::from_tensor(&Tensor::zeros(1, DType::F32, &Device::Cpu)?)?,
            norm,
        })
    }

    /// Normalised power `[B, T]` from normalised inputs `x` `[B, T, 5]` and `s` `[B, 2]`.
    pub fn forward(&self, x: &Tensor, s: &Tensor) -> candle_core::Result<Tensor> {
        let mut x = x.clone();
        let mut skip: Option<Tensor> = None;
        for b in &self.blocks {
            let h1 = b.c1.forward(&x, b.dilation)?.relu()?;
            let h2 = b.c2.forward(&h1, b.dilation)?.relu()?;
            let short = match &b.shortcut {
                Some(c) => c.forward(&x, 1)?,
                None => x.clone(),
            };
            x = (&h2 + short)?.relu()?;
            skip = Some(match skip {
                Some(sk) => (sk + h2)?,
                None => h2,
            });
        }
        let emb = skip.expect("at least one block");
        let st = s
            .matmul(&self.dense_s)?
            .broadcast_add(&self.dense_b)?
            .unsqueeze(1)?;
        let hid = emb
            .broadcast_matmul(&self.dense_e)?
            .broadcast_add(&st)?
            .relu()?;
        hid.broadcast_matmul(&self.out_w)?
            .squeeze(2)?
            .broadcast_add(&self.out_b)
    }

    fn vars(&self) -> Vec<Var> {
        let mut v: Vec<Var> = self
            .blocks
            .iter()
            .flat_map(|b| {
                let mut v = b.c1.vars();
                v.extend(b.c2.vars());
                if let Some(s) = &b.shortcut {
                    v.extend(s.vars());
                }
                v
            })
            .collect();
        v.extend([
            self.dense_e.clone(),
            self.dense_s.clone(),
            self.dense_b.clone(),
            self.out_w.clone(),
            self.out_b.clone(),
        ]);
        v
    }

    /// Framework-neutral copy of the weights, for export.
    pub fn weights(&self) -> candle_core::Result<TcnWeights> {
        let flat = |v: &Var| v.as_tensor().flatten_all()?.to_vec1::<f32>();
        Ok(TcnWeights {
            blocks: self
                .blocks
                .iter()
                .map(|b| {
                    Ok(BlockWeights {
                        dilation: b.dilation,
                        conv1: b.c1.weights()?,
                        conv2: b.c2.weights()?,
                        shortcut: b.shortcut.as_ref().map(Conv::weights).transpose()?,
                    })
                })
                .collect::<candle_core::Result<_>>()?,
            dense_embedding: flat(&self.dense_e)?,
            dense_static: flat(&self.dense_s)?,
            dense_bias: flat(&self.dense_b)?,
            out_w: flat(&self.out_w)?,
            out_b: flat(&self.out_b)?[0],
            norm: self.norm.clone(),
        })
    }

    /// Power in watts over a whole flight (one causal pass).
    pub fn predict_flight_w(&self, f: &Flight) -> candle_core::Result<Vec<f64>> {
        let (x, s) = inputs(&self.norm, std::slice::from_ref(f), 0, f.rows.len())?;
        let y = self.forward(&x, &s)?.squeeze(0)?.to_vec1::<f32>()?;
        Ok(y.iter()
            .map(|v| (v * self.norm.power_std_w + self.norm.power_mean_w) as f64)
            .collect())
    }
}

/// Copies of the variables' values (the best epoch's weights).
pub(super) fn snapshot(vars: &[Var]) -> candle_core::Result<Vec<Tensor>> {
    vars.iter().map(|v| v.as_tensor().copy()).collect()
}

/// Puts back values taken by [`snapshot`].
pub(super) fn restore(vars: &[Var], values: &[Tensor]) -> candle_core::Result<()> {
    for (v, t) in vars.iter().zip(values) {
        v.set(t)?;
    }
    Ok(())
}

/// Normalisation statistics of the training flights.
pub fn normalisation_of(flights: &[&Flight]) -> Normalisation {
    let mut tv = [(0.0f64, 0.0f64); 5];
    let mut st = [(0.0f64, 0.0f64); 2];
    let mut pw = (0.0f64, 0.0f64);
    let mut n = 0.0;
    for f in flights {
        for (r, p) in f.rows.iter().zip(&f.power_w) {
            let v = r.to_array();
            for i in 0..5 {
                tv[i].0 += v[i] as f64;
                tv[i].1 += (v[i] as f64).powi(2);
            }
            let s = [f.density_kgpm3, f.payload_kg];
            for i in 0..2 {
                st[i].0 += s[i];
                st[i].1 += s[i] * s[i];
            }
            pw.0 += p;
            pw.1 += p * p;
            n += 1.0;
        }
    }
    let stats = |(s, s2): (f64, f64)| {
        let m = s / n;
        (
            m as f32,
            ((s2 / n - m * m).max(1e-12).sqrt() as f32).max(1e-3),
        )
    };
    let (tvm, tvs): (Vec<f32>, Vec<f32>) = tv.iter().map(|&x| stats(x)).unzip();
    let (stm, sts): (Vec<f32>, Vec<f32>) = st.iter().map(|&x| stats(x)).unzip();
    let (pm, ps) = stats(pw);
    Normalisation {
        time_varying_mean: tvm,
        time_varying_std: tvs,
        static_mean: stm,
        static_std: sts,
        power_mean_w: pm,
        power_std_w: ps,
    }
}

/// Normalised input tensors for steps `start..start + len` of each flight (zero-padded).
fn inputs(
    norm: &Normalisation,
    flights: &[Flight],
    start: usize,
    len: usize,
) -> candle_core::Result<(Tensor, Tensor)> {
    let mut x = vec![0.0f32; flights.len() * len * 5];
    let mut s = vec![0.0f32; flights.len() * 2];
    for (b, f) in flights.iter().enumerate() {
        for k in 0..len.min(f.rows.len().saturating_sub(start)) {
            let row = norm.time_varying(&f.rows[start + k]);
            x[(b * len + k) * 5..(b * len + k) * 5 + 5].copy_from_slice(&row);
        }
        s[b * 2..b * 2 + 2]
            .copy_from_slice(&norm.static_features(f.density_kgpm3 as f32, f.payload_kg as f32));
    }
    Ok((
        Tensor::from_vec(x, (flights.len(), len, 5), &Device::Cpu)?,
        Tensor::from_vec(s, (flights.len(), 2), &Device::Cpu)?,
    ))
}

/// A batch of random training windows: inputs, normalised targets, loss mask.
fn batch(
    norm: &Normalisation,
    train: &[&Flight],
    cfg: &TcnConfig,
    warmup: usize,
    rng: &mut ChaCha8Rng,
) -> candle_core::Result<(Tensor, Tensor, Tensor, Tensor)> {
    let w = cfg.window_steps;
    let total: usize = train.iter().map(|f| f.rows.len()).sum();
    let mut windows = Vec::with_capacity(cfg.batch_windows);
    let mut y = vec![0.0f32; cfg.batch_windows * w];
    let mut m = vec![0.0f32; cfg.batch_windows * w];
    for b in 0..cfg.batch_windows {
        // Flights are drawn in proportion to their length, so every step is equally likely.
        let mut pick = rng.random_range(0..total);
        let f = train.iter().find(|f| {
            if pick < f.rows.len() {
                return true;
            }
            pick -= f.rows.len();
            false
        });
        let f = f.expect("pick within total");
        let start = if f.rows.len() > w {
            rng.random_range(0..=f.rows.len() - w)
        } else {
            0
        };
        let piece = Flight {
            rows: f.rows[start..(start + w).min(f.rows.len())].to_vec(),
            power_w: f.power_w[start..(start + w).min(f.rows.len())].to_vec(),
            ..(*f).clone()
        };
        for (k, &p) in piece.power_w.iter().enumerate() {
            y[b * w + k] = (p as f32 - norm.power_mean_w) / norm.power_std_w;
            let has_history = start == 0 || k >= warmup;
            m[b * w + k] = if has_history && p >= super::MIN_VALID_POWER_W {
                1.0
            } else {
                0.0
            };
        }
        windows.push(piece);
    }
    let (x, s) = inputs(norm, &windows, 0, w)?;
    let shape = (cfg.batch_windows, w);
    Ok((
        x,
        s,
        Tensor::from_vec(y, shape, &Device::Cpu)?,
        Tensor::from_vec(m, shape, &Device::Cpu)?,
    ))
}

/// Mean over flights of the per-flight power MAPE, %.
pub fn mean_mape(net: &Net, flights: &[&Flight]) -> candle_core::Result<f64> {
    let mut sum = 0.0;
    for f in flights {
        sum += mape_percent(&net.predict_flight_w(f)?, &f.power_w);
    }
    Ok(sum / flights.len() as f64)
}

/// Trains a TCN with early stopping; `progress` receives one report per epoch and may end the
/// training there ([`ControlFlow::Break`]: a cancelled fit). Returns the network restored to
/// its best validation epoch, and the number of epochs run.
pub fn train_tcn(
    cfg: &TcnConfig,
    train: &[&Flight],
    validation: &[&Flight],
    progress: &mut dyn FnMut(&EpochReport) -> ControlFlow<()>,
) -> Result<(Net, usize), TrainError> {
    let net = Net::new(cfg, normalisation_of(train))?;
    let warmup = 1 + cfg.dilations.iter().map(|d| 2 * d).sum::<usize>();
    let mut opt = AdamW::new(
        net.vars(),
        ParamsAdamW {
            lr: cfg.learning_rate,
            weight_decay: 0.0,
            ..Default::default()
        },
    )?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed);
    let total: usize = train.iter().map(|f| f.rows.len()).sum();
    let batches = total.div_ceil(cfg.window_steps * cfg.batch_windows).max(1);
    let (mut best, mut best_epoch, mut since_lr) = (f64::INFINITY, 0, 0);
    let mut best_weights = snapshot(&net.vars())?;
    let mut epochs = 0;
    for epoch in 1..=cfg.max_epochs {
        let t0 = Instant::now();
        let mut loss_sum = 0.0;
        for _ in 0..batches {
            let (x, s, y, m) = batch(&net.norm, train, cfg, warmup, &mut rng)?;
            let err = (net.forward(&x, &s)? - y)?.sqr()?.mul(&m)?;
            let loss = (err.sum_all()? / m.sum_all()?.to_scalar::<f32>()?.max(1.0) as f64)?;
            opt.backward_step(&loss)?;
            loss_sum += loss.to_scalar::<f32>()? as f64;
        }
        let val = mean_mape(&net, validation)?;
        epochs = epoch;
        let go_on = progress(&EpochReport {
            epoch,
            train_loss: loss_sum / batches as f64,
            validation_mape_percent: val,
            learning_rate: opt.learning_rate(),
            seconds: t0.elapsed().as_secs_f64(),
        });
        if val < best {
            best = val;
            best_epoch = epoch;
            since_lr = 0;
            best_weights = snapshot(&net.vars())?;
        } else {
            since_lr += 1;
            if since_lr >= cfg.lr_patience {
                opt.set_learning_rate(opt.learning_rate() * 0.5);
                since_lr = 0;
            }
            if epoch - best_epoch >= cfg.patience {
                break;
            }
        }
        if go_on.is_break() {
            break;
        }
    }
    restore(&net.vars(), &best_weights)?;
    Ok((net, epochs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::FeatureRow;

    /// A synthetic flight whose power depends on its inputs with one step of lag.
    fn synthetic(id: u32, n: usize, seed: u64) -> Flight {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let rows: Vec<FeatureRow> = (0..n)
            .map(|k| {
                let v = 6.0 + 4.0 * ((k as f32 + seed as f32 * 17.0) * 0.01).sin();
                FeatureRow {
                    airspeed_mps: v,
                    airspeed_x_mps: v,
                    airspeed_y_mps: rng.random_range(-1.0..1.0),
                    vertspd_mps: 0.0,
                    aoa_rad: -0.02 * v,
                }
            })
            .collect();
        let power_w = (0..n)
            .map(|k| 400.0 + 8.0 * rows[k.saturating_sub(1)].airspeed_mps as f64)
            .collect();
        Flight {
            id,
            time_s: (0..n).map(|k| k as f64 * 0.1).collect(),
            rows,
            power_w,
            theta_rad: vec![0.0; n],
            density_kgpm3: 1.2,
            payload_kg: 0.0,
        }
    }

    /// The candle forward pass equals the framework-neutral reference of its exported weights,
    /// and a short run on a few flights lowers the loss.
    #[test]
    fn short_training_lowers_loss_and_matches_reference_forward() {
        let flights: Vec<Flight> = (0..4).map(|i| synthetic(i, 700, i as u64)).collect();
        let refs: Vec<&Flight> = flights.iter().collect();
        let cfg = TcnConfig {
            filters: 8,
            max_epochs: 6,
            patience: 10,
            window_steps: 200,
            batch_windows: 4,
            ..Default::default()
        };
        let mut reports = Vec::new();
        let (net, _) = train_tcn(&cfg, &refs[..3], &refs[3..], &mut |r| {
            reports.push(*r);
            ControlFlow::Continue(())
        })
        .unwrap();
        assert!(
            reports.last().unwrap().train_loss < 0.5 * reports[0].train_loss,
            "{reports:?}"
        );
        let w = net.weights().unwrap();
        let seq = crate::energy::FeatureSequence {
            rows: flights[3].rows.clone(),
            density_kgpm3: 1.2,
            payload_kg: 0.0,
        };
        let reference = w.forward(&seq);
        let ours = net.predict_flight_w(&flights[3]).unwrap();
        for (a, b) in ours.iter().zip(&reference) {
            assert!((a - *b as f64).abs() <= 1e-4 * b.abs() as f64, "{a} vs {b}");
        }
    }
}
