//! Risk from energy samples: the risk profile G(e, b), VaR and CVaR, histograms and summaries.
//!
//! Pure functions on slices; no simulation or I/O. Failed runs enter as the worst case, risk
//! [`RiskProfile::max_risk`], so they are never dropped silently.

mod decision;
mod error;
mod histogram;
mod profile;
mod stats;
mod stratified;
mod tail;

pub use decision::{Decision, DecisionRule, Verdict, decide, wilson_95};
pub use error::RiskError;
pub use histogram::Histogram;
pub use profile::{RiskLevel, RiskProfile};
pub use stats::{EnergySummary, Quantiles, quantile_sorted};
pub use stratified::{StratifiedRisks, summarise_stratified_risk};
pub use tail::{
    MIN_TAIL_SAMPLES, RiskSummary, TailEstimate, TailInterval, summarise_risk, tail_interval,
    tail_of,
};
