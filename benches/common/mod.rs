//! What more than one bench measures the same way.

use std::time::Instant;

/// Single-thread f32 GEMM rate (nalgebra / matrixmultiply, 512^3), GFLOP/s: the best of 5
/// trials, since a shared machine's first trial is often slowed by a neighbour.
pub fn matmul_gflops() -> f64 {
    let n = 512;
    let a = nalgebra::DMatrix::<f32>::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f32 * 0.1);
    let b = a.transpose();
    let mut c = nalgebra::DMatrix::<f32>::zeros(n, n);
    let reps = 8;
    a.mul_to(&b, &mut c);
    let best = (0..5)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..reps {
                a.mul_to(&b, &mut c);
            }
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    std::hint::black_box(&c);
    2.0 * (n as f64).powi(3) * reps as f64 / best / 1e9
}
