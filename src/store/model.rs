//! What the store holds, independent of the database behind it: job kinds, statuses, records
//! and the outcomes of its operations. Every enum has one stable name per variant, the form
//! written to the database (and, through the API's wire types, shown to clients).

use std::ops::Range;

/// Gives an enum its stored names: `as_str`, `from_stored` and `ALL`, and `Display` as the
/// stored name.
macro_rules! stored_names {
    ($ty:ty { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// Every variant.
            pub const ALL: &'static [Self] = &[$(<$ty>::$variant),+];

            /// The stable name written to the database.
            pub const fn as_str(self) -> &'static str {
                match self {
                    $(<$ty>::$variant => $name),+
                }
            }

            /// The variant with this stored name.
            pub fn from_stored(name: &str) -> Option<Self> {
                Self::ALL.iter().copied().find(|v| v.as_str() == name)
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

/// What a job computes; its request and result formats follow from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JobKind {
    /// An [`AssessmentRequest`](crate::assess::dto::AssessmentRequest) run as a job.
    Assessment,
    /// A coverage sweep ([`SweepRequest`](crate::sweep::SweepRequest)), run in chunks of goals.
    Sweep,
    /// A site's wind fields computed with OpenFOAM from an operator's buildings
    /// ([`SiteBuildRequest`](crate::site_build::SiteBuildRequest)).
    SiteBuild,
    /// A vehicle package fitted from uploaded flights
    /// ([`VehicleFitRequest`](crate::vehicle_upload::VehicleFitRequest)).
    VehicleFit,
}

stored_names!(JobKind {
    Assessment => "assessment",
    Sweep => "sweep",
    SiteBuild => "site_build",
    VehicleFit => "vehicle_fit",
});

impl JobKind {
    /// The kinds that hold a worker for minutes to an hour: each has workers of its own, so
    /// they never hold up assessments and sweeps.
    pub const LONG: [Self; 2] = [Self::SiteBuild, Self::VehicleFit];

    /// `'site_build', 'vehicle_fit'`: the long kinds' stored names as an SQL list.
    pub fn long_sql_list() -> String {
        Self::LONG
            .iter()
            .map(|k| format!("'{}'", k.as_str()))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Which kinds of job a worker takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KindFilter {
    Any,
    Only(JobKind),
    /// Every kind but the [long](JobKind::LONG) ones.
    Short,
}

impl KindFilter {
    /// The kind a claim is limited to, if any.
    pub fn only(self) -> Option<JobKind> {
        match self {
            Self::Only(k) => Some(k),
            _ => None,
        }
    }

    /// Whether a claim passes over the long kinds.
    pub fn short(self) -> bool {
        self == Self::Short
    }
}

/// Lifecycle of a job (the OGC API - Processes vocabulary).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JobStatus {
    Accepted,
    Running,
    Successful,
    Failed,
    Dismissed,
}

stored_names!(JobStatus {
    Accepted => "accepted",
    Running => "running",
    Successful => "successful",
    Failed => "failed",
    Dismissed => "dismissed",
});

impl JobStatus {
    /// The statuses a job never leaves.
    pub const FINAL: [JobStatus; 3] = [
        JobStatus::Successful,
        JobStatus::Failed,
        JobStatus::Dismissed,
    ];

    /// Whether the job will not change any more.
    pub fn is_final(self) -> bool {
        Self::FINAL.contains(&self)
    }
}

/// Lifecycle of one chunk of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ChunkStatus {
    /// Nobody holds it.
    Pending,
    /// A worker holds it under a lease.
    Running,
    /// Its result is stored.
    Done,
}

stored_names!(ChunkStatus { Pending => "pending", Running => "running", Done => "done" });

/// One stored job.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRecord {
    pub id: String,
    pub kind: JobKind,
    pub status: JobStatus,
    /// The request body, JSON.
    pub request: String,
    /// SHA-256 of the request body (idempotency checks).
    pub request_sha256: String,
    pub idempotency_key: Option<String>,
    pub progress: f64,
    pub created_at_ms: i64,
    pub started_at_ms: Option<i64>,
    pub finished_at_ms: Option<i64>,
    /// The result, JSON, when successful.
    pub result: Option<String>,
    /// Why it failed.
    pub error: Option<String>,
    /// How many times a worker started it (more than 1 after a restart or a take-over).
    pub attempts: i64,
    /// The worker holding it while it runs (a process name: host, pid, a random tag).
    pub lease_owner: Option<String>,
    /// Whose it is (the API key's tenant); none on a server without keys.
    pub tenant: Option<String>,
}

/// Which jobs a listing holds: where a field is none, any.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JobFilter {
    pub kind: Option<JobKind>,
    pub status: Option<JobStatus>,
    pub tenant: Option<String>,
}

/// An idempotency key as stored: each tenant's keys are its own (tenant names hold no line
/// feed, header values cannot).
pub fn scoped_idempotency_key(tenant: Option<&str>, key: &str) -> String {
    match tenant {
        Some(t) => format!("{t}\n{key}"),
        None => key.to_string(),
    }
}

/// What an insert did.
#[derive(Debug, Clone, PartialEq)]
pub enum Insert {
    Created(JobRecord),
    /// The idempotency key was used before with the same body: the first job.
    Existing(JobRecord),
    /// The idempotency key was used before with a different body.
    KeyConflict,
    /// `waiting` jobs are already accepted, the most allowed.
    QueueFull {
        waiting: usize,
    },
}

impl Insert {
    /// What a submission whose idempotency key `job` already holds gets: that job when it is
    /// the same request (kind and body digest), a conflict otherwise.
    pub fn retried(job: JobRecord, kind: JobKind, request_sha256: &str) -> Self {
        if job.request_sha256 == request_sha256 && job.kind == kind {
            Insert::Existing(job)
        } else {
            Insert::KeyConflict
        }
    }
}

/// Where a job's webhook (its `callback_url`) stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CallbackStatus {
    /// Not delivered yet: due once the job is final, then after each failed attempt's backoff.
    Pending,
    /// A POST was answered with a 2xx.
    Delivered,
    /// Given up: every attempt failed, or the URL is no longer allowed.
    Failed,
}

stored_names!(CallbackStatus { Pending => "pending", Delivered => "delivered", Failed => "failed" });

/// One job's webhook: where it goes and how its delivery went.
#[derive(Debug, Clone, PartialEq)]
pub struct CallbackRecord {
    pub job_id: String,
    pub url: String,
    pub status: CallbackStatus,
    /// POSTs tried and answered (or failed) so far; one cut short by a crash is not counted.
    pub attempts: i64,
    /// When the next attempt is due (once the job is final), ms since the epoch.
    pub next_attempt_at_ms: i64,
    pub last_attempt_at_ms: Option<i64>,
    /// What went wrong with the last attempt (`HTTP 503`, `connection refused`).
    pub last_error: Option<String>,
    pub delivered_at_ms: Option<i64>,
}

/// How one delivery attempt ended, as the store records it.
#[derive(Debug, Clone, PartialEq)]
pub enum CallbackAttempt {
    Delivered,
    /// Failed; tried again `retry_in_ms` from now.
    Retry {
        error: String,
        retry_in_ms: i64,
    },
    /// Failed for good.
    GiveUp {
        error: String,
    },
}

/// A chunk a worker holds.
#[derive(Debug, Clone, PartialEq)]
pub struct ChunkClaim {
    pub job_id: String,
    pub chunk: i64,
    /// The items (e.g. goal indices) it covers.
    pub items: Range<usize>,
}

/// Chunks and items of a job, all and done.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkProgress {
    pub chunks: usize,
    pub done_chunks: usize,
    pub items: usize,
    pub done_items: usize,
}

impl ChunkProgress {
    pub fn all_done(&self) -> bool {
        self.done_chunks == self.chunks
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    macro_rules! round_trips {
        ($ty:ty) => {
            for &v in <$ty>::ALL {
                assert_eq!(<$ty>::from_stored(v.as_str()), Some(v));
            }
            assert_eq!(<$ty>::from_stored("no such name"), None);
        };
    }

    #[test]
    fn stored_names_round_trip() {
        round_trips!(JobKind);
        round_trips!(JobStatus);
        round_trips!(ChunkStatus);
        round_trips!(CallbackStatus);
        assert_eq!(JobStatus::ALL.len(), 5);
        assert!(JobStatus::FINAL.iter().all(|s| s.is_final()));
        assert!(!JobStatus::Running.is_final() && !JobStatus::Accepted.is_final());
    }
}
