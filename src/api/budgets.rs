//! What each use case may ask of this server, checked in one place: on the validated values
//! (which validation, off the async runtime, has already built), before any work; each check is
//! a few sums. A request beyond its budget is a 422: a synchronous one pointing to the jobs, a
//! job naming its field. (A site build's cell estimate is checked with its spec, in `sites.rs`:
//! it needs the repaired buildings that only the check's blocking task holds.)

use super::problem::ApiError;
use crate::assess::{
    FieldError, UseCaseError, ValidRoute, simulated_flight_hours, typical_flight_hours,
};
use crate::config::ServerConfig;

/// The share of the request timeout a synchronous request's typical computing may take: the
/// rest is room for a busier moment than the one measured.
const SYNC_SHARE_OF_TIMEOUT: f64 = 0.5;

/// Why a synchronous request would not finish in time here, `None` when it would: at `cost` wall
/// seconds per simulated flight-second, its typical flight (`typical_h`, each what-if search at
/// its typical evaluations) must take at most [`SYNC_SHARE_OF_TIMEOUT`] of the timeout, and its
/// most (`budget_h`, every search at its budget) at most the whole timeout.
fn sync_refusal(cost: f64, typical_h: f64, budget_h: f64, timeout_s: f64) -> Option<String> {
    let (typical_s, most_s) = (typical_h * 3600.0 * cost, budget_h * 3600.0 * cost);
    let measured = format!(
        "{:.2} us per simulated flight-second, measured here",
        cost * 1e6
    );
    let allowed_s = SYNC_SHARE_OF_TIMEOUT * timeout_s;
    if typical_s > allowed_s {
        Some(format!(
            "about {typical_s:.0} s of computing on this server ({measured}, for {typical_h:.1} h of simulated flight), more than {allowed_s:.0} s of the {timeout_s} s request timeout"
        ))
    } else if most_s > timeout_s {
        Some(format!(
            "up to {most_s:.0} s of computing on this server ({measured}, for the {budget_h:.1} h of simulated flight its what-if searches may take), more than the {timeout_s} s request timeout"
        ))
    } else {
        None
    }
}

/// A synchronous assessment: its runs and simulated flight-hours (every what-if evaluation at
/// its most) within the synchronous budget, and its time at `cost` wall seconds per simulated
/// flight-second (measured here) within the request timeout ([`sync_refusal`]).
pub(super) fn sync_assessment(
    config: &ServerConfig,
    routes: &[ValidRoute],
    cost: f64,
) -> Result<(), ApiError> {
    let runs: usize = routes.iter().map(|v| v.budget_runs()).sum();
    if runs > config.sync_max_runs {
        return Err(ApiError::TooLargeForSync {
            detail: format!(
                "{runs} runs in total; synchronous requests take at most {}",
                config.sync_max_runs
            ),
        });
    }
    // Runs times route duration bounds the work, whatever the mix of runs and route lengths.
    let flight_hours = simulated_flight_hours(routes);
    if flight_hours > config.sync_max_flight_hours {
        return Err(ApiError::TooLargeForSync {
            detail: format!(
                "{flight_hours:.0} h of simulated flight in total; synchronous requests take at most {} h",
                config.sync_max_flight_hours
            ),
        });
    }
    // A request that cannot finish in time is sent to the jobs now, not after timing out.
    match sync_refusal(
        cost,
        typical_flight_hours(routes),
        flight_hours,
        config.request_timeout_s,
    ) {
        Some(detail) => Err(ApiError::TooLargeForSync { detail }),
        None => Ok(()),
    }
}

/// An assessment job: its simulated flight-hours within `job_max_flight_hours`.
pub(super) fn assessment_job(config: &ServerConfig, routes: &[ValidRoute]) -> Result<(), ApiError> {
    let flight_hours = simulated_flight_hours(routes);
    if flight_hours > config.job_max_flight_hours {
        return Err(UseCaseError::invalid(
            "routes",
            format!(
                "{flight_hours:.0} h of simulated flight in total (runs x route duration); a job takes at most {} h",
                config.job_max_flight_hours
            ),
        )
        .into());
    }
    Ok(())
}

/// A sweep: its goals times runs per goal within `sweep_max_runs`.
pub(super) fn sweep(
    config: &ServerConfig,
    goals: usize,
    runs_per_goal: u64,
) -> Result<(), ApiError> {
    let runs = (goals as u128) * u128::from(runs_per_goal);
    if runs > config.sweep_max_runs as u128 {
        return Err(ApiError::Invalid(vec![FieldError {
            field: "runs_per_goal".into(),
            detail: format!(
                "{goals} goals x {runs_per_goal} runs = {runs} runs; a sweep may ask for at most {}",
                config.sweep_max_runs
            ),
        }]));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::sync_refusal;

    /// The typical flight must fit in half the timeout and the budget's most in all of it.
    #[test]
    fn a_synchronous_request_is_refused_when_its_typical_or_its_most_does_not_fit() {
        // 10 ms per flight-second: an hour of flight is 36 s.
        let cost = 1e-2;
        assert_eq!(sync_refusal(cost, 0.2, 0.8, 30.0), None); // 7.2 s and 28.8 s
        let typical = sync_refusal(cost, 0.5, 0.5, 30.0).unwrap(); // 18 s > 15 s
        assert!(
            typical.starts_with("about 18 s") && typical.contains("more than 15 s"),
            "{typical}"
        );
        let most = sync_refusal(cost, 0.2, 0.9, 30.0).unwrap(); // 32.4 s > 30 s
        assert!(
            most.starts_with("up to 32 s") && most.contains("what-if"),
            "{most}"
        );
        // Before anything is measured every request fits.
        assert_eq!(sync_refusal(0.0, 1e9, 1e9, 30.0), None);
    }
}
