use crate::math::Vec3;
use crate::site::Site;

/// A planned route: straight legs between waypoints (ENU m, z above the site's ground datum),
/// an optional hover at each waypoint, each leg flown at its cruise speed (ground or air speed,
/// as the flight profile flies).
///
/// A delivery is one route: it may land at waypoints on the way ([`GroundStop`]s: down to the
/// ground, motors off for a while, take off again) and change its payload at waypoints
/// ([`PayloadChange`]s). The landings cut it into sorties, each flown from rest on the ground
/// or at its first point, as the energy models' training flights were.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    points_m: Vec<Vec3>,
    hover_s: Vec<f64>,
    /// One per leg.
    leg_speeds_mps: Vec<f64>,
    /// By waypoint, ascending.
    payload_changes: Vec<PayloadChange>,
    /// By waypoint, ascending; never the first or the last.
    ground_stops: Vec<GroundStop>,
}

/// The payload from a waypoint on: it holds from the end of the waypoint's hover (a winch
/// lowers its parcel during the hover; an autopilot runs a gripper's release after the hold).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadChange {
    pub waypoint: usize,
    pub payload_kg: f64,
}

/// A landing at an interior waypoint on the ground (z = 0): the vehicle descends onto it, waits
/// `wait_s` with its motors off, and takes off again for the rest of the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundStop {
    pub waypoint: usize,
    pub wait_s: f64,
}

/// A stretch of a route flown with one payload within one sortie.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedSegment {
    pub sortie: usize,
    pub from_waypoint: usize,
    pub to_waypoint: usize,
    pub payload_kg: f64,
}

/// Longest wait on the ground, s.
pub const MAX_GROUND_WAIT_S: f64 = 86_400.0;

/// Why a route was refused; indices refer to waypoints.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RouteError {
    #[error("a route needs at least 2 waypoints, got {count}")]
    TooFewWaypoints { count: usize },
    #[error("waypoint {index} has a non-finite coordinate")]
    NonFinite { index: usize },
    #[error("waypoint {index} altitude {z_m} m is below the ground datum (0 m)")]
    BelowGround { index: usize, z_m: f64 },
    #[error("waypoint {index} hover time {hover_s} s must be finite, >= 0 and <= 3600")]
    BadHover { index: usize, hover_s: f64 },
    #[error("cruise airspeed {airspeed_mps} m/s must be in (0, 30]")]
    BadAirspeed { airspeed_mps: f64 },
    #[error("cruise speed {speed_mps} m/s from waypoint {index} must be in (0, 30]")]
    BadLegSpeed { index: usize, speed_mps: f64 },
    #[error("route is {length_m} m long; at most {max_m} m is accepted")]
    TooLong { length_m: f64, max_m: f64 },
    #[error("waypoint {index} lies outside the wind field of site '{site}'")]
    OutsideSite { index: usize, site: String },
    #[error(
        "waypoint {index} is a landing, but its altitude is {z_m} m: a landing is on the ground (0 m)"
    )]
    LandingInTheAir { index: usize, z_m: f64 },
    #[error(
        "waypoint {index} is a landing and hovers {hover_s} s: time on the ground is its wait, not a hover"
    )]
    HoverOnTheGround { index: usize, hover_s: f64 },
    #[error("waypoint {index}: a landing must lie between the first and the last waypoint")]
    LandingAtAnEnd { index: usize },
    #[error(
        "waypoint {index} waits {wait_s} s on the ground; it must be finite, >= 0 and <= 86400"
    )]
    BadGroundWait { index: usize, wait_s: f64 },
    #[error("waypoint {index} payload {payload_kg} kg must be in [0, 50]")]
    BadPayload { index: usize, payload_kg: f64 },
    #[error("leg {index} -> {next} passes through building {building} of site '{site}'", next = index + 1)]
    ThroughBuilding {
        index: usize,
        building: usize,
        site: String,
    },
}

/// Longest route accepted, m (a Matrice 100 battery lasts well under 20 km).
pub const MAX_ROUTE_LENGTH_M: f64 = 50_000.0;

impl Route {
    /// Validates the geometry on its own (finite, above ground, sane hovers and speed), every
    /// leg at one cruise speed.
    pub fn new(
        points_m: Vec<Vec3>,
        hover_s: Vec<f64>,
        cruise_airspeed_mps: f64,
    ) -> Result<Self, RouteError> {
        if !valid_speed(cruise_airspeed_mps) {
            return Err(RouteError::BadAirspeed {
                airspeed_mps: cruise_airspeed_mps,
            });
        }
        let legs = points_m.len().saturating_sub(1);
        Self::with_leg_speeds(points_m, hover_s, vec![cruise_airspeed_mps; legs])
    }

    /// [`Route::new`] with a cruise speed per leg (`leg_speeds_mps[i]` from waypoint `i`).
    pub fn with_leg_speeds(
        points_m: Vec<Vec3>,
        hover_s: Vec<f64>,
        leg_speeds_mps: Vec<f64>,
    ) -> Result<Self, RouteError> {
        if points_m.len() < 2 {
            return Err(RouteError::TooFewWaypoints {
                count: points_m.len(),
            });
        }
        for (index, p) in points_m.iter().enumerate() {
            if p.iter().any(|c| !c.is_finite()) {
                return Err(RouteError::NonFinite { index });
            }
            if p.z < 0.0 {
                return Err(RouteError::BelowGround { index, z_m: p.z });
            }
        }
        for (index, &h) in hover_s.iter().enumerate() {
            if !(h.is_finite() && (0.0..=3600.0).contains(&h)) {
                return Err(RouteError::BadHover { index, hover_s: h });
            }
        }
        assert_eq!(
            (hover_s.len(), leg_speeds_mps.len() + 1),
            (points_m.len(), points_m.len()),
            "a hover per waypoint, a speed per leg"
        );
        if let Some(index) = leg_speeds_mps.iter().position(|v| !valid_speed(*v)) {
            return Err(RouteError::BadLegSpeed {
                index,
                speed_mps: leg_speeds_mps[index],
            });
        }
        let route = Self {
            points_m,
            hover_s,
            leg_speeds_mps,
            payload_changes: Vec::new(),
            ground_stops: Vec::new(),
        };
        let length_m = route.length_m();
        if length_m > MAX_ROUTE_LENGTH_M {
            return Err(RouteError::TooLong {
                length_m,
                max_m: MAX_ROUTE_LENGTH_M,
            });
        }
        Ok(route)
    }

    /// The route with landings and payload changes at waypoints (each list by waypoint,
    /// ascending, one entry per waypoint at most).
    pub fn with_stops(
        mut self,
        ground_stops: Vec<GroundStop>,
        payload_changes: Vec<PayloadChange>,
    ) -> Result<Self, RouteError> {
        let last = self.points_m.len() - 1;
        for g in &ground_stops {
            let index = g.waypoint;
            assert!(index <= last, "a ground stop at a waypoint of the route");
            if index == 0 || index == last {
                return Err(RouteError::LandingAtAnEnd { index });
            }
            let z_m = self.points_m[index].z;
            if z_m != 0.0 {
                return Err(RouteError::LandingInTheAir { index, z_m });
            }
            let hover_s = self.hover_s[index];
            if hover_s != 0.0 {
                return Err(RouteError::HoverOnTheGround { index, hover_s });
            }
            if !(g.wait_s.is_finite() && (0.0..=MAX_GROUND_WAIT_S).contains(&g.wait_s)) {
                return Err(RouteError::BadGroundWait {
                    index,
                    wait_s: g.wait_s,
                });
            }
        }
        for c in &payload_changes {
            assert!(
                c.waypoint <= last,
                "a payload change at a waypoint of the route"
            );
            if !(c.payload_kg.is_finite() && (0.0..=50.0).contains(&c.payload_kg)) {
                return Err(RouteError::BadPayload {
                    index: c.waypoint,
                    payload_kg: c.payload_kg,
                });
            }
        }
        let ascending = |w: &[usize]| w.windows(2).all(|p| p[0] < p[1]);
        assert!(
            ascending(&ground_stops.iter().map(|g| g.waypoint).collect::<Vec<_>>())
                && ascending(
                    &payload_changes
                        .iter()
                        .map(|c| c.waypoint)
                        .collect::<Vec<_>>()
                ),
            "stops and payload changes by waypoint, ascending"
        );
        self.ground_stops = ground_stops;
        self.payload_changes = payload_changes;
        Ok(self)
    }

    /// Landings on the way, by waypoint.
    pub fn ground_stops(&self) -> &[GroundStop] {
        &self.ground_stops
    }

    /// Payload changes, by waypoint.
    pub fn payload_changes(&self) -> &[PayloadChange] {
        &self.payload_changes
    }

    /// The sorties: waypoint index ranges from a take-off (or the start) to a landing (or the
    /// end), each sharing its landing waypoint with the next sortie's start.
    pub fn sorties(&self) -> Vec<std::ops::RangeInclusive<usize>> {
        let mut starts = vec![0];
        starts.extend(self.ground_stops.iter().map(|g| g.waypoint));
        let mut ends: Vec<usize> = self.ground_stops.iter().map(|g| g.waypoint).collect();
        ends.push(self.points_m.len() - 1);
        starts.into_iter().zip(ends).map(|(a, b)| a..=b).collect()
    }

    /// The route's segments in order, `initial_kg` carried from the start: a new one at every
    /// take-off and wherever the payload changes on the way.
    pub fn segments(&self, initial_kg: f64) -> Vec<PlannedSegment> {
        let mut out: Vec<PlannedSegment> = Vec::new();
        for (sortie, w) in self.sorties().into_iter().enumerate() {
            let (from, to) = (*w.start(), *w.end());
            let mut payload_kg = self.payload_on_leg_kg(initial_kg, from);
            out.push(PlannedSegment {
                sortie,
                from_waypoint: from,
                to_waypoint: to,
                payload_kg,
            });
            for c in &self.payload_changes {
                if from < c.waypoint && c.waypoint < to && c.payload_kg != payload_kg {
                    out.last_mut().expect("pushed above").to_waypoint = c.waypoint;
                    payload_kg = c.payload_kg;
                    out.push(PlannedSegment {
                        sortie,
                        from_waypoint: c.waypoint,
                        to_waypoint: to,
                        payload_kg,
                    });
                }
            }
        }
        out
    }

    /// The payload on leg `leg` (from waypoint `leg`), kg: the last change at or before it,
    /// `initial_kg` before any.
    pub fn payload_on_leg_kg(&self, initial_kg: f64, leg: usize) -> f64 {
        self.payload_changes
            .iter()
            .take_while(|c| c.waypoint <= leg)
            .last()
            .map_or(initial_kg, |c| c.payload_kg)
    }

    /// Heaviest payload carried anywhere on the route, kg.
    pub fn heaviest_payload_kg(&self, initial_kg: f64) -> f64 {
        self.payload_changes
            .iter()
            .map(|c| c.payload_kg)
            .fold(initial_kg, f64::max)
    }

    /// Total time on the ground at the landings on the way, s.
    pub fn total_ground_wait_s(&self) -> f64 {
        self.ground_stops.iter().map(|g| g.wait_s).sum()
    }

    /// Checks the route against a site: every waypoint inside the field, no leg through a building.
    pub fn check_site(&self, site: &Site) -> Result<(), RouteError> {
        if let Some(index) = self
            .points_m
            .iter()
            .position(|p| !site.contains_horizontally(p))
        {
            return Err(RouteError::OutsideSite {
                index,
                site: site.name.clone(),
            });
        }
        for (index, w) in self.points_m.windows(2).enumerate() {
            if let Some(building) = site.first_building_hit(&w[0], &w[1]) {
                return Err(RouteError::ThroughBuilding {
                    index,
                    building,
                    site: site.name.clone(),
                });
            }
        }
        Ok(())
    }

    pub fn points_m(&self) -> &[Vec3] {
        &self.points_m
    }

    pub fn hover_s(&self) -> &[f64] {
        &self.hover_s
    }

    /// Cruise speed of each leg, m/s.
    pub fn leg_speeds_mps(&self) -> &[f64] {
        &self.leg_speeds_mps
    }

    /// Total path length, m.
    pub fn length_m(&self) -> f64 {
        self.points_m.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    }

    /// Total planned hover time, s.
    pub fn total_hover_s(&self) -> f64 {
        self.hover_s.iter().sum()
    }
}

fn valid_speed(v: f64) -> bool {
    v.is_finite() && v > 0.0 && v <= 30.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64, z: f64) -> Vec3 {
        Vec3::new(x, y, z)
    }

    #[test]
    fn rejects_bad_routes_with_the_offending_index() {
        assert_eq!(
            Route::new(vec![p(0.0, 0.0, 0.0)], vec![0.0], 5.0),
            Err(RouteError::TooFewWaypoints { count: 1 })
        );
        assert_eq!(
            Route::new(
                vec![p(0.0, 0.0, 0.0), p(f64::NAN, 0.0, 0.0)],
                vec![0.0, 0.0],
                5.0
            ),
            Err(RouteError::NonFinite { index: 1 })
        );
        assert!(matches!(
            Route::new(
                vec![p(0.0, 0.0, -1.0), p(1.0, 0.0, 0.0)],
                vec![0.0, 0.0],
                5.0
            ),
            Err(RouteError::BelowGround { index: 0, .. })
        ));
        assert!(matches!(
            Route::new(
                vec![p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0)],
                vec![0.0, -1.0],
                5.0
            ),
            Err(RouteError::BadHover { index: 1, .. })
        ));
        assert!(matches!(
            Route::new(
                vec![p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0)],
                vec![0.0, 0.0],
                0.0
            ),
            Err(RouteError::BadAirspeed { .. })
        ));
        assert!(matches!(
            Route::new(
                vec![p(0.0, 0.0, 0.0), p(1e6, 0.0, 0.0)],
                vec![0.0, 0.0],
                5.0
            ),
            Err(RouteError::TooLong { .. })
        ));
    }

    fn site_with_a_building() -> Site {
        use crate::wind::{DirectionalField, VectorGrid};
        let grid = VectorGrid::new(
            Vec3::zeros(),
            Vec3::repeat(10.0),
            [11, 11, 1],
            vec![[1.0, 0.0, 0.0]; 121],
        )
        .unwrap();
        Site {
            name: "test".into(),
            description: String::new(),
            field: std::sync::Arc::new(
                DirectionalField::new(vec![0.0, 180.0], vec![grid.clone(), grid], 10.0).unwrap(),
            ),
            geo_origin: None,
            buildings: vec![crate::geometry::Prism {
                footprint_m: vec![[40.0, 40.0], [60.0, 40.0], [60.0, 60.0], [40.0, 60.0]],
                height_m: 30.0,
            }],
        }
    }

    #[test]
    fn site_check_refuses_buildings_and_outside_points() {
        let site = site_with_a_building();
        let hov = vec![0.0; 3];
        let over = Route::new(
            vec![p(10.0, 50.0, 0.0), p(10.0, 50.0, 40.0), p(90.0, 50.0, 40.0)],
            hov.clone(),
            8.0,
        )
        .unwrap();
        assert_eq!(over.check_site(&site), Ok(()));
        let through = Route::new(
            vec![p(10.0, 50.0, 0.0), p(10.0, 50.0, 20.0), p(90.0, 50.0, 20.0)],
            hov.clone(),
            8.0,
        )
        .unwrap();
        assert_eq!(
            through.check_site(&site),
            Err(RouteError::ThroughBuilding {
                index: 1,
                building: 0,
                site: "test".into()
            })
        );
        let outside = Route::new(
            vec![
                p(10.0, 50.0, 0.0),
                p(10.0, 50.0, 20.0),
                p(150.0, 50.0, 20.0),
            ],
            hov,
            8.0,
        )
        .unwrap();
        assert_eq!(
            outside.check_site(&site),
            Err(RouteError::OutsideSite {
                index: 2,
                site: "test".into()
            })
        );
    }

    /// A drop-off landing at waypoint 3 and a payload lowered mid-air at waypoint 5: two
    /// sorties, three segments; a change to the payload already carried starts none.
    #[test]
    fn landings_cut_sorties_and_payload_changes_cut_segments() {
        let pts = vec![
            p(0.0, 0.0, 0.0),
            p(0.0, 0.0, 30.0),
            p(100.0, 0.0, 30.0),
            p(100.0, 0.0, 0.0),
            p(100.0, 0.0, 30.0),
            p(50.0, 0.0, 30.0),
            p(0.0, 0.0, 0.0),
        ];
        let route = Route::new(pts, vec![0.0; 7], 8.0)
            .unwrap()
            .with_stops(
                vec![GroundStop {
                    waypoint: 3,
                    wait_s: 30.0,
                }],
                vec![
                    PayloadChange {
                        waypoint: 3,
                        payload_kg: 0.25,
                    },
                    PayloadChange {
                        waypoint: 4,
                        payload_kg: 0.25,
                    },
                    PayloadChange {
                        waypoint: 5,
                        payload_kg: 0.0,
                    },
                ],
            )
            .unwrap();
        assert_eq!(route.sorties(), vec![0..=3, 3..=6]);
        let seg = |sortie, from_waypoint, to_waypoint, payload_kg| PlannedSegment {
            sortie,
            from_waypoint,
            to_waypoint,
            payload_kg,
        };
        assert_eq!(
            route.segments(0.5),
            vec![seg(0, 0, 3, 0.5), seg(1, 3, 5, 0.25), seg(1, 5, 6, 0.0)]
        );
        assert_eq!(route.heaviest_payload_kg(0.5), 0.5);
        assert_eq!(route.payload_on_leg_kg(0.5, 2), 0.5);
        assert_eq!(route.payload_on_leg_kg(0.5, 4), 0.25);
        assert_eq!(route.total_ground_wait_s(), 30.0);
        let stop = |waypoint, wait_s| GroundStop { waypoint, wait_s };
        let base = || {
            Route::new(
                vec![p(0.0, 0.0, 0.0), p(0.0, 0.0, 30.0), p(9.0, 0.0, 0.0)],
                vec![0.0, 0.0, 0.0],
                8.0,
            )
            .unwrap()
        };
        assert!(matches!(
            base().with_stops(vec![stop(1, 5.0)], vec![]),
            Err(RouteError::LandingInTheAir { index: 1, .. })
        ));
        assert_eq!(
            base().with_stops(vec![stop(2, 5.0)], vec![]),
            Err(RouteError::LandingAtAnEnd { index: 2 })
        );
    }

    #[test]
    fn length_and_hover() {
        let r = Route::new(
            vec![p(0.0, 0.0, 0.0), p(0.0, 0.0, 20.0), p(30.0, 40.0, 20.0)],
            vec![0.0, 3.0, 5.0],
            10.0,
        )
        .unwrap();
        assert!((r.length_m() - 70.0).abs() < 1e-12);
        assert_eq!(r.total_hover_s(), 8.0);
    }
}
