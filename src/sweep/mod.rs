//! Coverage sweeps: from a take-off point, which goals can a drone reach and return from under a
//! risk limit? The [`request`] is validated into a plan of goals; per goal an out-and-back
//! [`mission`] is planned around the site's buildings and assessed like any route; the
//! [`coverage`] map and area follow, exported as [`geojson`] or a PNG [`heatmap`].

pub mod coverage;
pub mod geojson;
pub mod heatmap;
pub mod mission;
pub mod request;

pub use coverage::{CvarMap, GoalResult, GoalStatus, SweepResult, assemble, run_goals, run_sweep};
pub use geojson::{contour_polygons, sweep_geojson};
pub use heatmap::sweep_png;
pub use mission::{Mission, MissionError, MissionSpec, plan_out_and_back, prisms_of};
pub use request::{
    GoalLayout, PointDto, SweepError, SweepPlan, SweepRequest, grid_goals, sample_goals,
};
