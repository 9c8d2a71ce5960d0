//! TCN inference throughput of each engine: tract, and the native kernel with each instruction
//! set this CPU has. Time steps per second for batch sizes 1 to 16 on 1 and 2 threads
//! (independent batches in parallel), the speed-up over tract at the same batch, and GFLOP/s
//! beside the machine's f32 matrix-multiply rate measured in the same run.
//!
//! `cargo bench --bench inference --features tract` (tract is the baseline).

use flightrisk::energy::tcn::{
    BLOCK_STEPS, Isa, MAX_TILE_STEPS, NativeTcn, OnnxEnergyModel, Runtime, TcnWeights,
    weights_from_onnx,
};
use flightrisk::energy::{EnergyModel, FeatureRow, FeatureSequence};
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

type Engine = Box<dyn Fn(&[FeatureSequence]) + Sync>;

mod common;

fn sequence(len: usize, k: usize) -> FeatureSequence {
    FeatureSequence {
        rows: (0..len)
            .map(|t| {
                let v = 6.0 + 3.0 * ((t + 31 * k) as f32 * 0.01).sin();
                FeatureRow {
                    airspeed_mps: v,
                    airspeed_x_mps: 0.9 * v,
                    airspeed_y_mps: 0.5,
                    vertspd_mps: 0.3,
                    aoa_rad: -0.02 * v,
                }
            })
            .collect(),
        density_kgpm3: 1.2,
        payload_kg: 0.0,
    }
}

/// A 30-minute flight's sequence (18,000 steps) on one thread, whole (every layer over the
/// whole flight, as before time blocks) and in time blocks of [`BLOCK_STEPS`] (what `forward`
/// does), alternated three times: the same bits, and what staying in cache is worth.
fn long_flight(name: &str, weights: &TcnWeights, flops: f64, peak: f64) {
    let net = NativeTcn::new(weights);
    let seq = sequence(18_000, 0);
    let whole = seq.rows.len().next_multiple_of(MAX_TILE_STEPS);
    assert_eq!(
        net.forward_in_blocks(&seq, whole),
        net.forward_in_blocks(&seq, BLOCK_STEPS)
    );
    let mut best = [f64::INFINITY; 2];
    for _ in 0..3 {
        for (b, block) in best.iter_mut().zip([whole, BLOCK_STEPS]) {
            let t = Instant::now();
            drop(net.forward_in_blocks(&seq, block));
            *b = b.min(t.elapsed().as_secs_f64());
        }
    }
    let rate = |s: f64| flops * seq.rows.len() as f64 / s / 1e9;
    println!(
        "{name:6} | native-{} | 1 thread | one 18,000-step flight | whole {:.1} GFLOP/s ({:.0} % of matmul), blocks of {BLOCK_STEPS} {:.1} GFLOP/s ({:.0} %): {:.2} x",
        net.isa().as_str(),
        rate(best[0]),
        100.0 * rate(best[0]) / peak,
        rate(best[1]),
        100.0 * rate(best[1]) / peak,
        best[0] / best[1]
    );
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let peak = common::matmul_gflops();
    println!("f32 matmul 512^3 (1 thread): {peak:.1} GFLOP/s");
    let steps = 1024;
    for manifest in ["s-tcn.json", "b-tcn.json"] {
        let path = root.join("models").join(manifest);
        if !path.exists() {
            println!("{manifest}: not present, skipped");
            continue;
        }
        let (tract, m) = OnnxEnergyModel::load_with(&path, Runtime::Tract).unwrap();
        let flops = tract.info().flops_per_step.unwrap();
        let bytes = std::fs::read(path.with_file_name(&m.onnx_file)).unwrap();
        let weights = weights_from_onnx(&bytes).expect("our exporter's layout");
        let mut engines: Vec<(String, Engine)> = vec![(
            "tract".into(),
            Box::new(move |b: &[FeatureSequence]| drop(tract.predict_power_w(b).unwrap())),
        )];
        for isa in [Isa::Portable, Isa::Avx2Fma, Isa::Avx512] {
            if isa.is_supported() {
                let net = NativeTcn::with_isa(&weights, isa);
                engines.push((
                    format!("native-{}", isa.as_str()),
                    Box::new(move |b: &[FeatureSequence]| {
                        b.iter().for_each(|s| drop(net.forward(s)))
                    }),
                ));
            }
        }
        long_flight(&m.name, &weights, flops, peak);
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for batch in [1usize, 4, 16] {
                let batches: Vec<Vec<FeatureSequence>> = (0..threads)
                    .map(|j| (0..batch).map(|k| sequence(steps, k + j)).collect())
                    .collect();
                let mut tract_rate = None;
                for (name, engine) in &engines {
                    let run = || pool.install(|| batches.par_iter().for_each(|b| engine(b)));
                    run();
                    let reps = (64 / batch).clamp(4, 16);
                    let t = Instant::now();
                    for _ in 0..reps {
                        run();
                    }
                    let secs = t.elapsed().as_secs_f64();
                    let rate = (reps * threads * batch * steps) as f64 / secs;
                    let base = *tract_rate.get_or_insert(rate);
                    let gflops = flops * rate / 1e9;
                    println!(
                        "{:6} | {name:15} | {threads} thread(s) | batch {batch:2} x {steps} steps | {rate:.2e} steps/s = {:.1} x tract | {gflops:.1} GFLOP/s = {:.0} % of {threads} x matmul peak",
                        m.name,
                        rate / base,
                        100.0 * gflops / (peak * threads as f64)
                    );
                }
            }
        }
    }
}
