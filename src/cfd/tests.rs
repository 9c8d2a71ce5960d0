use super::*;
use crate::math::GeoOrigin;
use crate::site::format::GridSpec;
use std::path::Path;

#[test]
fn layouts_have_the_promised_shape() {
    let campus = campus_layout();
    assert_eq!(campus.len(), 10);
    assert!(campus.iter().all(|b| (5.0..=35.0).contains(&b.height_m)));
    let city = city_layout();
    assert!(city.len() >= 64, "{}", city.len());
    assert_eq!(campus, campus_layout(), "seeded");
}

#[test]
fn case_frame_puts_the_wind_along_plus_x() {
    // Wind from the North blows South: South (0, -1) maps to +x.
    let rot = downwind(0.0);
    let q = to_case([0.0, -10.0], [0.0, 0.0], rot);
    assert!((q[0] - 10.0).abs() < 1e-9 && q[1].abs() < 1e-9, "{q:?}");
    // From the West: East maps to +x.
    let q = to_case([10.0, 0.0], [0.0, 0.0], downwind(270.0));
    assert!((q[0] - 10.0).abs() < 1e-9 && q[1].abs() < 1e-9, "{q:?}");
}

fn options(tiny: bool) -> OwnSiteOptions {
    OwnSiteOptions {
        name: "town".into(),
        directions: 12,
        resolution_m: 5.0,
        tiny,
    }
}

/// An own-area site's grid covers its buildings with the documented margin and height;
/// the CFD domain holds the grid; the tiny case keeps the extent on a coarse grid.
#[test]
fn an_own_site_is_sized_around_its_buildings() {
    let b = campus_layout();
    let spec = own_site(
        &options(false),
        b.clone(),
        GeoOrigin::default(),
        "test".into(),
        Default::default(),
    );
    let g = spec.grid;
    let far = |i: usize| g.origin_m[i] + (g.size[i] - 1) as f64 * g.spacing_m[i];
    for p in b.iter().flat_map(|b| &b.footprint_m) {
        for i in 0..2 {
            assert!(
                p[i] - g.origin_m[i] >= 40.0 - 1e-9 && far(i) - p[i] >= 40.0 - 1e-9,
                "{p:?} {g:?}"
            );
        }
    }
    let tallest = b.iter().map(|b| b.height_m).fold(0.0, f64::max);
    assert!(far(2) >= 1.5 * tallest, "{g:?}");
    assert_eq!(spec.directions_from_deg.len(), 12);
    assert_eq!(spec.directions_from_deg[3], 90.0);
    assert!(spec.quality_gate);
    assert!(spec.mesh.domain_height_m >= 4.0 * tallest);
    let (r, _) = site_circle(&g);
    let case = case_for(&spec, 0.0);
    assert!(case.domain_min[0] < -r && case.domain_max[1] > r);
    let tiny = own_site(
        &options(true),
        b,
        GeoOrigin::default(),
        "test".into(),
        Default::default(),
    );
    assert_eq!(tiny.directions_from_deg, vec![0.0, 180.0]);
    assert!(
        !tiny.quality_gate && tiny.grid.len() < 100,
        "{:?}",
        tiny.grid
    );
    let far_tiny = tiny.grid.origin_m[0] + (tiny.grid.size[0] - 1) as f64 * tiny.grid.spacing_m[0];
    assert!((far_tiny - far(0)).abs() < 1e-6);
    assert_eq!(options(false).min_building_m(), 5.0);
}

/// The gate passes the shipped sites' figures (residuals near 1e-3, divergence 0.01,
/// 0.3 % unresolved) and fails a case stopped early, a noisy field or a coarse mesh.
#[test]
fn the_quality_gate_passes_the_shipped_sites_and_fails_bad_builds() {
    let fig = |r: f64, d: f64, u: f64| QualityFigures {
        max_residual: r,
        max_relative_divergence: d,
        max_unresolved_share: u,
    };
    assert!(fig(1.3e-3, 0.014, 0.003).misses(&QUALITY).is_empty());
    let m = fig(0.05, 0.014, 0.003).misses(&QUALITY);
    assert!(m.len() == 1 && m[0].contains("not converged"), "{m:?}");
    assert_eq!(fig(1e-3, 0.2, 0.1).misses(&QUALITY).len(), 2);
}

#[test]
fn the_committed_sites_have_their_quality_figures() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("windfields");
    let of_site_dir = |dir: &Path| {
        let text = std::fs::read_to_string(dir.join("site.json")).ok()?;
        QualityFigures::of_site(dir, &serde_json::from_str(&text).ok()?)
    };
    for name in ["campus", "city", "helsinki-erottaja"] {
        let q = of_site_dir(&root.join(name)).unwrap();
        assert!(q.misses(&QUALITY).is_empty(), "{name}: {q:?}");
        assert!(
            q.max_residual > 1e-5 && q.max_relative_divergence > 1e-4,
            "{name}: {q:?}"
        );
    }
    // City's unresolved nodes (79 to 118 of 39,366): the computed share.
    let city = of_site_dir(&root.join("city")).unwrap();
    assert!(
        (city.max_unresolved_share - 118.0 / 39_366.0).abs() < 2e-3,
        "{city:?}"
    );
    assert!(of_site_dir(&root.join("nowhere")).is_none());
}

#[test]
fn the_cell_estimate_is_near_the_shipped_meshes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let recorded = |name: &str| {
        let text =
            std::fs::read_to_string(root.join("windfields").join(name).join("site.json")).unwrap();
        let m: serde_json::Value = serde_json::from_str(&text).unwrap();
        m["provenance"]["directions"][0]["case"]["cells"]
            .as_f64()
            .unwrap()
    };
    let osm = std::fs::read_to_string(root.join("examples/sites/helsinki-erottaja.osm")).unwrap();
    let raw = crate::site::footprints::read_osm(&osm).unwrap();
    let options = OwnSiteOptions {
        name: "helsinki-erottaja".into(),
        directions: 12,
        resolution_m: 5.0,
        tiny: false,
    };
    let rules = crate::site::footprints::ImportRules {
        origin: None,
        area: None,
        min_size_m: options.min_building_m(),
    };
    let (b, origin, report) = crate::site::footprints::site_buildings(&raw, &rules).unwrap();
    let helsinki = own_site(&options, b, origin, String::new(), report);
    for (spec, name) in [
        (shipped_site(ShippedSite::Campus, false), "campus"),
        (shipped_site(ShippedSite::City, false), "city"),
        (helsinki, "helsinki-erottaja"),
    ] {
        let (estimate, real) = (estimated_cells(&spec) as f64, recorded(name));
        eprintln!("{name}: estimated {estimate}, meshed {real}");
        assert!(
            (estimate / real - 1.0).abs() < 0.1,
            "{name}: estimated {estimate}, meshed {real}"
        );
    }
}

#[test]
fn a_uniform_field_has_no_divergence() {
    let g = GridSpec {
        origin_m: [0.0; 3],
        spacing_m: [5.0; 3],
        size: [4, 4, 4],
    };
    let data = vec![[3.0f32, 1.0, 0.0]; g.len()];
    assert_eq!(relative_divergence(&data, &vec![0; g.len()], &g), 0.0);
}
