//! The hawkins importer against the raw arrays: at probe points our ENU field reproduces the
//! map's speed and direction after the documented frame conversion.

use crate::common;

use flightrisk::math::Vec3;
use flightrisk::wind::hawkins::read_hawkins;
use flightrisk::wind::{InletCondition, WindField};

/// Minimal independent reader of the raw float64 arrays (header skipped by its length field).
fn raw(path: &std::path::Path) -> Vec<f64> {
    let b = std::fs::read(path).unwrap();
    let header_len = u16::from_le_bytes([b[8], b[9]]) as usize;
    b[10 + header_len..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

#[test]
fn field_matches_raw_probes_for_every_inlet_direction() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let dir = data.join("windfields/hawkins");
    let map = read_hawkins(&dir).unwrap();
    let dirs = raw(&dir.join("dataset_hawkins.npy"));
    let mags = raw(&dir.join("dataset_hawkins_mag.npy"));
    let at = |a: &[f64], p: usize, q: usize, d: usize| a[(p * 4 + q) * 36 + d];
    assert_eq!(dirs.len(), 682 * 4 * 36);
    assert_eq!(map.obstacle_mask.iter().filter(|m| **m).count(), 100);
    for d in [0usize, 9, 18, 27, 35] {
        let theta = at(&dirs, 0, 0, d);
        // Inlet angle theta (towards, CCW from North) is the "from" bearing 180 - theta.
        let field = map.field.at_inlet(InletCondition {
            direction_from_deg: 180.0 - theta,
            speed_mps: 10.0,
        });
        for p in (0..682).step_by(37) {
            let (x_north, y_west) = (at(&dirs, p, 1, d), at(&dirs, p, 2, d));
            let w = field.velocity_at(&Vec3::new(-y_west, x_north, 20.0));
            let m = at(&mags, p, 3, d);
            assert!(
                (w.norm() - m).abs() < 1e-3 * (1.0 + m),
                "speed at probe {p}, dir {d}: {} vs {m}",
                w.norm()
            );
            if m > 0.5 {
                // Direction back in the map's frame: angle from North towards West.
                let phi = (-w.x).atan2(w.y).to_degrees().rem_euclid(360.0);
                let diff =
                    (phi - at(&dirs, p, 3, d).rem_euclid(360.0) + 540.0).rem_euclid(360.0) - 180.0;
                assert!(
                    diff.abs() < 0.01,
                    "direction at probe {p}: {phi} vs {}",
                    at(&dirs, p, 3, d)
                );
            }
        }
    }
}

/// The map's flow follows its inlet: a wind "from the South" (inlet angle 0, towards North)
/// blows North on average over the site.
#[test]
fn mean_flow_follows_inlet_direction() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let map = read_hawkins(&data.join("windfields/hawkins")).unwrap();
    let field = map.field.at_inlet(InletCondition {
        direction_from_deg: 180.0,
        speed_mps: 10.0,
    });
    let (lo, hi) = map.field.bounds_m();
    let mut sum = Vec3::zeros();
    for i in 0..20 {
        for j in 0..20 {
            let p = Vec3::new(
                lo.x + (hi.x - lo.x) * i as f64 / 19.0,
                lo.y + (hi.y - lo.y) * j as f64 / 19.0,
                20.0,
            );
            sum += field.velocity_at(&p);
        }
    }
    assert!(
        sum.y > 5.0 * sum.x.abs(),
        "mean flow {sum:?} should point North"
    );
}

/// `flightrisk windfield import hawkins` writes a site folder that loads back to the same field.
#[test]
fn imported_site_folder_reproduces_the_field() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let map = read_hawkins(&data.join("windfields/hawkins")).unwrap();
    let out = std::env::temp_dir().join(format!("flightrisk-hawkins-site-{}", std::process::id()));
    flightrisk::site::format::write_site_dir(
        &out,
        "hawkins",
        "test",
        None,
        &map.field,
        &[],
        10.0,
        0.1,
        serde_json::json!({}),
    )
    .unwrap();
    let site = flightrisk::site::format::load_site_dir(&out).unwrap();
    assert_eq!(
        site.field.directions_from_deg(),
        map.field.directions_from_deg()
    );
    for (a, b) in site.field.grids().iter().zip(map.field.grids()) {
        assert_eq!(a.dims(), b.dims());
        for p in [Vec3::new(-100.0, -200.0, 20.0), Vec3::new(0.0, -50.0, 5.0)] {
            assert!((a.sample(&p) - b.sample(&p)).norm() < 1e-5);
        }
    }
    std::fs::remove_dir_all(&out).unwrap();
}
