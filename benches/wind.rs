//! Wind lookups in the Monte Carlo inner loop and site loading: ns per `velocity_at` on the
//! blended field of each site (random points inside its grid), and the time to load each site
//! folder, beside a baseline measured in the same run (an empty loop over the same points).
//!
//! `cargo bench --bench wind`

use flightrisk::math::Vec3;
use flightrisk::site::SiteCatalog;
use flightrisk::wind::{InletCondition, WindField};
use rand::{RngExt, SeedableRng};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = std::env::var_os("FLIGHTRISK_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("../shared/data"));
    let t = Instant::now();
    let sites = SiteCatalog::load(&data, &root.join("windfields")).unwrap();
    println!("all sites loaded in {:.3} s", t.elapsed().as_secs_f64());
    for name in sites.names() {
        let dir = root.join("windfields").join(&name);
        if dir.join("site.json").is_file() {
            let t = Instant::now();
            let _ = flightrisk::site::format::load_site_dir(&dir).unwrap();
            println!(
                "{name:8} | site folder loaded in {:.3} s",
                t.elapsed().as_secs_f64()
            );
        }
        let site = sites.get(&name).unwrap();
        let (lo, hi) = site.bounds_m();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let points: Vec<Vec3> = (0..1_000_000)
            .map(|_| {
                Vec3::new(
                    rng.random_range(lo.x..hi.x),
                    rng.random_range(lo.y..hi.y),
                    rng.random_range(5.0..60.0),
                )
            })
            .collect();
        let field = site.field.at_inlet(InletCondition {
            direction_from_deg: 215.0,
            speed_mps: 6.0,
        });
        let t = Instant::now();
        let mut acc = Vec3::zeros();
        for p in &points {
            acc += std::hint::black_box(*p);
        }
        let base = t.elapsed().as_secs_f64();
        std::hint::black_box(acc);
        let t = Instant::now();
        let mut acc = Vec3::zeros();
        for p in &points {
            acc += field.velocity_at(p);
        }
        let secs = t.elapsed().as_secs_f64();
        std::hint::black_box(acc);
        println!(
            "{name:8} | velocity_at {:.1} ns per lookup ({} grid nodes x {} directions; empty loop {:.1} ns)",
            secs / points.len() as f64 * 1e9,
            site.field.grids()[0].dims().iter().product::<usize>(),
            site.field.directions_from_deg().len(),
            base / points.len() as f64 * 1e9
        );
    }
}
