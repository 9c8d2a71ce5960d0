//! TCN inference throughput of each engine: tract, and the native kernel with each instruction
//! set this CPU has. Time steps per second for batch sizes 1 to 16 on 1 and 2 threads
//! (independent batches in parallel), the speed-up over tract at the same batch, and GFLOP/s
//! beside the machine's f32 matrix-multiply rate measured in the same run.
//!
//! `cargo bench --bench inference`

use flightrisk::energy::tcn::{Isa, NativeTcn, OnnxEnergyModel, Runtime, weights_from_onnx};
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
