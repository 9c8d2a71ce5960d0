//! The one error type of the use cases (an assessment, a sweep, a job), with typed sources. It
//! is mapped to problem+json in one place (`api::problem`) and to a job's stored failure in one
//! place (`jobs`).

use crate::energy::EnergyError;
use crate::risk::RiskError;
use crate::store::StoreError;

/// One invalid field: its JSON path (`routes[0].waypoints[2].alt_m`) and why.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FieldError {
    pub field: String,
    pub detail: String,
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.readable_detail())
    }
}

impl FieldError {
    /// The detail as people read it: an absurd number given (1e308) is not written out in
    /// full.
    pub fn readable_detail(&self) -> String {
        crate::plain_words::short_numbers(&self.detail)
    }
}

/// Why an assessment, a sweep or a job gave no answer.
#[derive(Debug, thiserror::Error)]
pub enum UseCaseError {
    /// The request is invalid; every field error found is listed.
    #[error("invalid request: {}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    Invalid(Vec<FieldError>),
    /// Dismissed, timed out, or interrupted by a shutdown.
    #[error("cancelled")]
    Cancelled,
    /// The energy model failed (a broken model file, or inference).
    #[error("energy model: {0}")]
    Energy(#[from] EnergyError),
    /// The statistics of an outcome could not be formed (non-finite energies: a bug).
    #[error("risk statistics: {0}")]
    Risk(#[from] RiskError),
    /// The job store failed.
    #[error("job store: {0}")]
    Store(#[from] StoreError),
    /// A stored request, chunk or result does not parse, or a result does not serialise.
    #[error("stored {what}: {source}")]
    Stored {
        what: &'static str,
        #[source]
        source: serde_json::Error,
    },
    /// The engine's work panicked or its task was lost.
    #[error("engine task: {0}")]
    Task(String),
    /// Stored state that cannot be: a job of an unknown kind, a sweep's chunks not covering
    /// its goals.
    #[error("inconsistent job: {0}")]
    Inconsistent(String),
    /// Another worker completed the job (its last chunk) first, or holds it now: it took the
    /// job over after this worker's lease ran out.
    #[error("finished or taken over by another worker")]
    FinishedElsewhere,
}

impl UseCaseError {
    /// One invalid field.
    pub fn invalid(field: &str, detail: impl ToString) -> Self {
        Self::Invalid(vec![FieldError {
            field: field.into(),
            detail: detail.to_string(),
        }])
    }

    /// A stored JSON document of `what` that does not parse or serialise.
    pub fn stored(what: &'static str) -> impl FnOnce(serde_json::Error) -> Self {
        move |source| Self::Stored { what, source }
    }
}
