//! tract-onnx as a TCN runtime (`--features tract`, which `train` turns on): one shared
//! decluttered graph with symbolic N and T, and plans optimised per concrete batch shape, cached
//! behind a mutex and shared through `Arc`, so rayon workers can call it concurrently. It runs
//! ONNX files of any layout, and it is the independent check that our exporter's graph computes
//! what the reference forward pass does (`onnx_model` tests, the training's export check).

use crate::energy::FeatureSequence;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use tract_onnx::prelude::*;

/// Batches are padded to a multiple of this many steps so a handful of plans serves all route
/// lengths. Padding goes at the end, where a causal model cannot see it.
pub const T_BUCKET_STEPS: usize = 128;

/// Sequences per tract call. Measured with `cargo bench --bench inference`: batches of 1 to 4
/// keep the activations in cache (b-TCN: 3.1e5 steps/s at 1, 1.5e5 at 64), so larger batches
/// are cut into runs of this size (a fixed partition, so results do not depend on threads).
pub const SUB_BATCH: usize = 4;

/// Most plans kept; beyond this the cache is cleared (plans are rebuilt in milliseconds).
const MAX_PLANS: usize = 64;

/// An ONNX TCN run by tract.
pub struct TractTcn {
    graph: TypedModel,
    plans: Mutex<HashMap<(usize, usize), Arc<TypedSimplePlan>>>,
}

impl TractTcn {
    /// Reads the file, keeping N and T symbolic until a batch shape is known.
    pub fn new(bytes: &[u8]) -> TractResult<Self> {
        let graph = tract_onnx::onnx()
            .model_for_read(&mut &bytes[..])?
            .into_typed()?
            .into_decluttered()?;
        Ok(Self {
            graph,
            plans: Mutex::new(HashMap::new()),
        })
    }

    /// Power per step of each sequence, in sub-batches of [`SUB_BATCH`].
    pub fn predict_power_w(&self, batch: &[FeatureSequence]) -> TractResult<Vec<Vec<f32>>> {
        let mut out = Vec::with_capacity(batch.len());
        for part in batch.chunks(SUB_BATCH) {
            out.extend(self.run(part)?);
        }
        Ok(out)
    }

    /// The plan for batches of `n` sequences of `t` steps, optimised for that shape.
    fn plan(&self, n: usize, t: usize) -> TractResult<Arc<TypedSimplePlan>> {
        if let Some(p) = self.plans.lock().expect("plan cache").get(&(n, t)) {
            return Ok(p.clone());
        }
        let subs: HashMap<Symbol, TDim> = [
            (self.graph.sym("N"), (n as i64).into()),
            (self.graph.sym("T"), (t as i64).into()),
        ]
        .into_iter()
        .collect();
        let plan = self
            .graph
            .set_symbols(&subs)?
            .into_optimized()?
            .into_runnable()?;
        let mut cache = self.plans.lock().expect("plan cache");
        if cache.len() >= MAX_PLANS {
            cache.clear();
        }
        cache.insert((n, t), plan.clone());
        Ok(plan)
    }

    fn run(&self, batch: &[FeatureSequence]) -> TractResult<Vec<Vec<f32>>> {
        let n = batch.len();
        let longest = batch.iter().map(|s| s.rows.len()).max().unwrap_or(0).max(1);
        let t = longest.div_ceil(T_BUCKET_STEPS) * T_BUCKET_STEPS;
        let mut tv = vec![0.0f32; n * t * 5];
        let mut st = vec![0.0f32; n * 2];
        for (i, s) in batch.iter().enumerate() {
            for k in 0..t {
                let Some(r) = s.rows.get(k).or(s.rows.last()) else {
                    break;
                };
                tv[(i * t + k) * 5..(i * t + k) * 5 + 5].copy_from_slice(&r.to_array());
            }
            st[i * 2] = s.density_kgpm3;
            st[i * 2 + 1] = s.payload_kg;
        }
        let tv = tract_ndarray::Array3::from_shape_vec((n, t, 5), tv)?.into_tensor();
        let st = tract_ndarray::Array2::from_shape_vec((n, 2), st)?.into_tensor();
        let out = self.plan(n, t)?.run(tvec!(tv.into(), st.into()))?;
        let power = out[0].to_plain_array_view::<f32>()?;
        Ok(batch
            .iter()
            .enumerate()
            .map(|(i, s)| (0..s.rows.len()).map(|k| power[[i, k]]).collect())
            .collect())
    }
}
