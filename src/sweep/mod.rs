//! Coverage sweeps: from a take-off point, which goals can a drone reach and return from under a
//! risk limit? Per goal an out-and-back [`mission`] planned around the site's buildings, then
//! assessed like any route; the [`coverage`] map and area follow.

pub mod coverage;
pub mod mission;

pub use coverage::{SweepError, SweepRequest, SweepResult, run_sweep, sample_goals, sweep_geojson};
pub use mission::{Mission, MissionError, MissionSpec, plan_out_and_back, prisms_of};
