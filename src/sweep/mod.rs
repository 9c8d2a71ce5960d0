//! Coverage sweeps: from a take-off point, which goals can a drone reach and return from under a
//! risk limit? The [`request`] is validated into a plan of goals; per goal an out-and-back
//! [`mission`] is planned around the site's buildings and assessed like any route; the
//! [`coverage`] map and area follow, exported as [`geojson`] or a PNG [`heatmap`]. The wire
//! types are in [`dto`].

pub mod coverage;
pub mod dto;
pub mod geojson;
pub mod heatmap;
pub mod mission;
pub mod request;

pub use coverage::{assemble, run_goals, run_sweep};
pub use dto::{
    CvarMap, GoalLayout, GoalResult, GoalStatus, MissionSpec, PlannerDto, PointDto, SweepRequest,
    SweepResult,
};
pub use geojson::{contour_polygons, sweep_geojson};
pub use heatmap::sweep_png;
pub use mission::{Mission, MissionError, MissionPlanner};
pub use request::{SweepPlan, grid_goals, sample_goals};
