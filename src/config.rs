//! Service settings from flags, environment variables and an optional TOML file, in that order
//! of precedence, over documented defaults. The layers are merged by figment: each source gives
//! the settings it sets, and the merged whole is read into [`ServerConfig`] once.

use crate::store::{PoolSettings, StoreLocation};
use figment::Figment;
use figment::providers::Serialized;
use figment::value::{Dict, Value};
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// The service's settings as given: `flightrisk serve` flags (each also reads the environment
/// variable it names) and, with the same type, the TOML file of `--config` (the same names in
/// snake_case). Each setting is declared once, here; unset ones fall back from the flags to
/// the file, then to [`ServerConfig::default`], which holds every default.
#[derive(Debug, Clone, Default, clap::Args, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ServeArgs {
    /// TOML file with any of the settings below (snake_case keys, e.g. `bind = "0.0.0.0:8080"`).
    #[arg(long, env = "FLIGHTRISK_CONFIG")]
    #[serde(skip)]
    pub config: Option<PathBuf>,
    /// Address to listen on. Default 127.0.0.1:8080.
    #[arg(long, env = "FLIGHTRISK_BIND")]
    pub bind: Option<SocketAddr>,
    /// Where the jobs live: a SQLite file (one host), or a `postgres://` URL that several
    /// replicas share. Default flightrisk-jobs.sqlite.
    #[arg(long, env = "FLIGHTRISK_DB", hide_env_values = true)]
    pub db: Option<String>,
    /// PostgreSQL connections this process holds at most. Default 8.
    #[arg(long, env = "FLIGHTRISK_DB_POOL_SIZE")]
    pub db_pool_size: Option<usize>,
    /// Seconds PostgreSQL may take to connect, to free a pooled connection, or to run one
    /// statement before the operation fails (503 to a client). Default 5.
    #[arg(long, env = "FLIGHTRISK_DB_TIMEOUT_S")]
    pub db_timeout_s: Option<f64>,
    /// Comma-separated bearer API keys (a list in the file), each `KEY`, `KEY TENANT` or
    /// `KEY TENANT admin`: a key sees its tenant's jobs only (a key without a tenant is a
    /// tenant of its own), an admin key every job. Without keys the server listens on
    /// loopback only and every caller sees every job.
    #[arg(long, env = "FLIGHTRISK_API_KEYS", hide_env_values = true, value_parser = List::parse)]
    pub api_keys: Option<List>,
    /// File with one API key per line, `KEY [TENANT [admin]]` as in `--api-keys` (# comments
    /// allowed), added to `--api-keys`.
    #[arg(long, env = "FLIGHTRISK_API_KEYS_FILE")]
    pub api_keys_file: Option<PathBuf>,
    /// Comma-separated origins allowed by CORS, `*` for any (a list in the file). Default:
    /// none.
    #[arg(long, env = "FLIGHTRISK_CORS_ORIGINS", value_parser = List::parse)]
    pub cors_origins: Option<List>,
    /// Largest request body, bytes. Default 1048576.
    #[arg(long, env = "FLIGHTRISK_MAX_BODY_BYTES")]
    pub max_body_bytes: Option<usize>,
    /// Routes per request. Default 100.
    #[arg(long, env = "FLIGHTRISK_MAX_ROUTES")]
    pub max_routes: Option<usize>,
    /// Waypoints per route (a mission's items). Default 1000 (at most 10000).
    #[arg(long, env = "FLIGHTRISK_MAX_WAYPOINTS")]
    pub max_waypoints: Option<usize>,
    /// Runs per route. Default 100000.
    #[arg(long, env = "FLIGHTRISK_MAX_RUNS_PER_ROUTE")]
    pub max_runs_per_route: Option<usize>,
    /// Total runs a synchronous POST /v1/assessments may ask for; larger requests go to
    /// /v1/assessment-jobs. Default 20000.
    #[arg(long, env = "FLIGHTRISK_SYNC_MAX_RUNS")]
    pub sync_max_runs: Option<usize>,
    /// Simulated flight time (runs x route duration, what-if evaluations included) a
    /// synchronous request may ask for, hours. Default 1000 (Case 1 with 1000 runs is 22 h; the
    /// delivery example's budget with both margins 576 h). What the computing would take is
    /// estimated too, at the cost measured here, and must fit half the request timeout.
    #[arg(long, env = "FLIGHTRISK_SYNC_MAX_FLIGHT_HOURS")]
    pub sync_max_flight_hours: Option<f64>,
    /// Simulated flight time (runs x route duration) one assessment job may ask for, hours.
    /// Default 50000 (about 10 minutes of the s-TCN on 2 cores).
    #[arg(long, env = "FLIGHTRISK_JOB_MAX_FLIGHT_HOURS")]
    pub job_max_flight_hours: Option<f64>,
    /// Longest flight of one run (its route at its commanded speeds, hovers included), hours;
    /// what one run may cost in CPU (its memory does not grow with it). Default 4.
    #[arg(long, env = "FLIGHTRISK_MAX_RUN_HOURS")]
    pub max_run_hours: Option<f64>,
    /// Lowest height above home at which a mission's legs with a horizontal part may fly, m
    /// (take-offs and landings are vertical); lower legs are refused naming the item. Default 3.
    #[arg(long, env = "FLIGHTRISK_MIN_LEG_HEIGHT_M")]
    pub min_leg_height_m: Option<f64>,
    /// Synchronous assessments computed at once; more get 429. Default 4.
    #[arg(long, env = "FLIGHTRISK_MAX_CONCURRENT_SYNC")]
    pub max_concurrent_sync: Option<usize>,
    /// Monte Carlo runs (goals x runs per goal) one sweep may ask for. Default 2000000
    /// (10000 goals at 200 runs; 1000 city goals at 200 runs take about 2 min on 2 cores).
    #[arg(long, env = "FLIGHTRISK_SWEEP_MAX_RUNS")]
    pub sweep_max_runs: Option<usize>,
    /// Assessment jobs waiting to run, and sweeps waiting, each kind in a queue of its own; more
    /// get 429. Default 100.
    #[arg(long, env = "FLIGHTRISK_MAX_QUEUED_JOBS")]
    pub max_queued_jobs: Option<usize>,
    /// Site builds waiting to run, in a queue of their own (they never hold up assessments or
    /// sweeps); more get 429. Default 10.
    #[arg(long, env = "FLIGHTRISK_MAX_QUEUED_SITE_BUILDS")]
    pub max_queued_site_builds: Option<usize>,
    /// Jobs run at once. Default 1.
    #[arg(long, env = "FLIGHTRISK_JOB_WORKERS")]
    pub job_workers: Option<usize>,
    /// Site builds (POST /v1/sites) this process runs at once, on workers of their own, each
    /// taking about `site_build_cases` cores; 0: this process neither accepts nor runs them.
    /// Default 1.
    #[arg(long, env = "FLIGHTRISK_MAX_CONCURRENT_SITE_BUILDS")]
    pub max_concurrent_site_builds: Option<usize>,
    /// OpenFOAM cases (inlet directions) one site build runs at once, each about one core.
    /// Default 1.
    #[arg(long, env = "FLIGHTRISK_SITE_BUILD_CASES")]
    pub site_build_cases: Option<usize>,
    /// Largest upload of flights for POST /v1/vehicles (a tar archive, gzip or not), bytes;
    /// the archive may unpack to eight times as much. Default 67108864 (64 MiB; the Matrice
    /// 100's 187 flights are 32 MB of CSV, 9 MB gzipped).
    #[arg(long, env = "FLIGHTRISK_MAX_VEHICLE_UPLOAD_BYTES")]
    pub max_vehicle_upload_bytes: Option<usize>,
    /// Vehicle fits (POST /v1/vehicles) this process runs at once, on workers of their own,
    /// each using every core for minutes; 0: this process neither accepts nor runs them.
    /// Only a server built with `--features train` fits. Default 1.
    #[arg(long, env = "FLIGHTRISK_MAX_CONCURRENT_VEHICLE_FITS")]
    pub max_concurrent_vehicle_fits: Option<usize>,
    /// Vehicle fits waiting to run, in a queue of their own; more get 429. Default 4.
    #[arg(long, env = "FLIGHTRISK_MAX_QUEUED_VEHICLE_FITS")]
    pub max_queued_vehicle_fits: Option<usize>,
    /// Cells per inlet direction a site build may mesh (estimated before it starts; more
    /// gets 422). Default 1000000 (the Helsinki extract at 5 m meshes 264000).
    #[arg(long, env = "FLIGHTRISK_MAX_SITE_CELLS")]
    pub max_site_cells: Option<usize>,
    /// Seconds a synchronous request may take before it is abandoned with 503. Default 30.
    #[arg(long, env = "FLIGHTRISK_REQUEST_TIMEOUT_S")]
    pub request_timeout_s: Option<f64>,
    /// Seconds a request body may take to arrive in full; a slower client gets 408. Default 30.
    #[arg(long, env = "FLIGHTRISK_BODY_TIMEOUT_S")]
    pub body_timeout_s: Option<f64>,
    /// Seconds a client has to send a request head, from connecting or from the previous
    /// response (so also how long an idle keep-alive connection stays open). Default 30.
    #[arg(long, env = "FLIGHTRISK_HEADER_READ_TIMEOUT_S")]
    pub header_read_timeout_s: Option<f64>,
    /// Connections served at once; past it a new connection gets 503 and is closed (8 probe
    /// slots still answer /healthz and /readyz). The open-file limit must allow it plus 200:
    /// raised up to the hard limit at start, else start-up fails. Default 512.
    #[arg(long, env = "FLIGHTRISK_MAX_CONNECTIONS")]
    pub max_connections: Option<usize>,
    /// Longest request URI, bytes; longer gets 414. Default 8192.
    #[arg(long, env = "FLIGHTRISK_MAX_URI_BYTES")]
    pub max_uri_bytes: Option<usize>,
    /// Seconds a shutdown waits for open connections and in-flight requests before abandoning
    /// them (running jobs are re-queued either way). Default 30.
    #[arg(long, env = "FLIGHTRISK_SHUTDOWN_DEADLINE_S")]
    pub shutdown_deadline_s: Option<f64>,
    /// Seconds a job or sweep chunk stays claimed by a worker that stopped renewing it (it
    /// renews every third of this); another worker or replica then takes it over. Default 30.
    #[arg(long, env = "FLIGHTRISK_LEASE_S")]
    pub lease_s: Option<f64>,
    /// URL prefixes a job's `callback_url` may lie under, comma-separated (a list in the file),
    /// e.g. `http://dispatch.internal:8000/hooks/`; plain HTTP only. Default: none (a
    /// `callback_url` is refused).
    #[arg(long, env = "FLIGHTRISK_WEBHOOK_ALLOW", value_parser = List::parse)]
    pub webhook_allow: Option<List>,
    /// File holding the secret webhooks are signed with (HMAC-SHA256 over the body, at least
    /// 32 bytes; replicas share it). Needed with `webhook_allow`.
    #[arg(long, env = "FLIGHTRISK_WEBHOOK_SECRET_FILE")]
    pub webhook_secret_file: Option<PathBuf>,
    /// Seconds a finished job and its result are kept. Default 604800 (7 days).
    #[arg(long, env = "FLIGHTRISK_JOB_RETENTION_S")]
    pub job_retention_s: Option<u64>,
    /// Monte Carlo threads. Default: all cores.
    #[arg(long, env = "FLIGHTRISK_THREADS")]
    pub threads: Option<usize>,
}

/// A list setting: comma-separated on the command line and in the environment, a list (or
/// one comma-separated string) in the TOML file. Blank items are dropped.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct List(pub Vec<String>);

impl List {
    fn parse(s: &str) -> Result<Self, String> {
        Ok(Self(split_list(s)))
    }
}

impl Serialize for List {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

/// A list setting read into its items.
fn list_items<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
    List::deserialize(d).map(|l| l.0)
}

/// `db` as given: a file path or a `postgres://` URL.
fn store_location<'de, D: serde::Deserializer<'de>>(d: D) -> Result<StoreLocation, D::Error> {
    String::deserialize(d).map(|db| StoreLocation::parse(&db))
}

impl<'de> Deserialize<'de> for List {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Form {
            Items(Vec<String>),
            Joined(String),
        }
        Ok(match Form::deserialize(d)? {
            Form::Items(items) => Self(split_list(&items.join(","))),
            Form::Joined(s) => Self(split_list(&s)),
        })
    }
}

/// Resolved settings of the service, read from the merged layers (a setting no layer gives
/// keeps its default). The keys file, the webhook allow-list and its secret are read into
/// `api_keys` and `webhooks` afterwards.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default)]
pub struct ServerConfig {
    pub bind: SocketAddr,
    #[serde(deserialize_with = "store_location")]
    pub db: StoreLocation,
    pub db_pool_size: usize,
    pub db_timeout_s: f64,
    /// Bearer keys; empty means no authentication (and loopback only).
    #[serde(deserialize_with = "list_items")]
    pub api_keys: Vec<String>,
    #[serde(deserialize_with = "list_items")]
    pub cors_origins: Vec<String>,
    pub max_body_bytes: usize,
    pub max_routes: usize,
    pub max_waypoints: usize,
    pub max_runs_per_route: usize,
    pub sync_max_runs: usize,
    pub sync_max_flight_hours: f64,
    pub job_max_flight_hours: f64,
    pub max_run_hours: f64,
    pub min_leg_height_m: f64,
    pub max_concurrent_sync: usize,
    pub sweep_max_runs: usize,
    pub max_queued_jobs: usize,
    pub max_queued_site_builds: usize,
    pub job_workers: usize,
    pub max_concurrent_site_builds: usize,
    pub site_build_cases: usize,
    pub max_site_cells: usize,
    pub max_vehicle_upload_bytes: usize,
    pub max_concurrent_vehicle_fits: usize,
    pub max_queued_vehicle_fits: usize,
    pub request_timeout_s: f64,
    pub body_timeout_s: f64,
    pub header_read_timeout_s: f64,
    pub max_connections: usize,
    pub max_uri_bytes: usize,
    pub shutdown_deadline_s: f64,
    pub lease_s: f64,
    pub job_retention_s: u64,
    /// Where job webhooks may go, and their signing secret.
    #[serde(skip)]
    pub webhooks: crate::jobs::Webhooks,
    pub threads: Option<usize>,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            db: StoreLocation::Sqlite(PathBuf::from("flightrisk-jobs.sqlite")),
            db_pool_size: 8,
            db_timeout_s: 5.0,
            api_keys: Vec::new(),
            cors_origins: Vec::new(),
            max_body_bytes: 1 << 20,
            max_routes: 100,
            max_waypoints: 1000,
            max_runs_per_route: 100_000,
            sync_max_runs: 20_000,
            sync_max_flight_hours: 1000.0,
            job_max_flight_hours: 50_000.0,
            max_run_hours: 4.0,
            min_leg_height_m: 3.0,
            max_concurrent_sync: 4,
            sweep_max_runs: 2_000_000,
            max_queued_jobs: 100,
            max_queued_site_builds: 10,
            job_workers: 1,
            max_concurrent_site_builds: 1,
            site_build_cases: 1,
            max_site_cells: 1_000_000,
            max_vehicle_upload_bytes: 64 << 20,
            max_concurrent_vehicle_fits: 1,
            max_queued_vehicle_fits: 4,
            request_timeout_s: 30.0,
            body_timeout_s: 30.0,
            header_read_timeout_s: 30.0,
            max_connections: 512,
            max_uri_bytes: 8192,
            shutdown_deadline_s: 30.0,
            lease_s: 30.0,
            job_retention_s: 7 * 24 * 3600,
            webhooks: crate::jobs::Webhooks::default(),
            threads: None,
        }
    }
}

/// A setting that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Toml {
        path: String,
        source: Box<toml::de::Error>,
    },
    #[error("{field}: {detail}")]
    Invalid { field: &'static str, detail: String },
    /// The merged settings do not read as settings (a value of the wrong form).
    #[error("settings: {0}")]
    Merge(#[from] Box<figment::Error>),
}

/// An allowed CORS origin is matched byte for byte against the `Origin` header browsers send,
/// `scheme://host[:port]`: one with a path, a trailing slash or capitals would never match, so
/// it is refused at start-up instead of leaving cross-origin calls failing unexplained.
fn check_origin(origin: &str) -> Result<(), String> {
    const FORM: &str = "an origin is scheme://host[:port] in lower case, as browsers send it";
    let uri: axum::http::Uri = origin
        .parse()
        .map_err(|e| format!("not a URL ({e}); {FORM}"))?;
    let (Some(scheme), Some(authority)) = (uri.scheme_str(), uri.authority()) else {
        return Err(format!("no scheme or host; {FORM}"));
    };
    if !matches!(scheme, "http" | "https") {
        return Err(format!("scheme {scheme:?} is not http or https"));
    }
    if authority.as_str().contains('@') {
        return Err(format!(
            "user information has no place in an origin; {FORM}"
        ));
    }
    if origin != format!("{scheme}://{authority}") || origin.bytes().any(|b| b.is_ascii_uppercase())
    {
        return Err(format!(
            "not an origin (a path, a trailing slash or capitals?); {FORM}"
        ));
    }
    Ok(())
}

fn split_list(s: &str) -> Vec<String> {
    s.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect()
}

fn read_keys_file(path: &Path) -> Result<Vec<String>, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.display().to_string(),
        source,
    })?;
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(String::from)
        .collect())
}

/// One API key as configured: `KEY`, `KEY TENANT` or `KEY TENANT admin` (an item of
/// `--api-keys`, a line of the keys file).
#[derive(Debug, Clone, PartialEq)]
pub struct ApiKeyEntry {
    pub key: String,
    /// Whose jobs it makes and sees: as given, else `key-` and 12 hex digits of the key's
    /// SHA-256 (the same at every start, so a key keeps its jobs).
    pub tenant: String,
    /// Sees every tenant's jobs.
    pub admin: bool,
}

impl ApiKeyEntry {
    /// The entry's parts; the reason (never echoing the key) when it is not one.
    pub fn parse(entry: &str) -> Result<Self, String> {
        let mut words = entry.split_whitespace();
        let key = words.next().ok_or("an empty entry")?;
        let tenant = words.next();
        let admin = match words.next() {
            None => false,
            Some("admin") => true,
            Some(_) => return Err("an entry is KEY, KEY TENANT or KEY TENANT admin".into()),
        };
        if words.next().is_some() {
            return Err("an entry is KEY, KEY TENANT or KEY TENANT admin".into());
        }
        let tenant = match tenant {
            Some(t) if is_tenant_name(t) => t.to_string(),
            Some(t) => {
                return Err(format!(
                    "tenant '{}' must be 1 to 64 of a-z, 0-9, '-' and '_'",
                    t.chars().take(64).collect::<String>().escape_debug()
                ));
            }
            None => {
                use sha2::Digest;
                let digest = sha2::Sha256::digest(key.as_bytes());
                format!("key-{}", hex::encode(&digest[..6]))
            }
        };
        Ok(Self {
            key: key.to_string(),
            tenant,
            admin,
        })
    }
}

fn is_tenant_name(t: &str) -> bool {
    (1..=64).contains(&t.len())
        && t.bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_')
}

/// The webhook settings from the allow-list and the secret's file.
fn webhooks(
    allow: Option<List>,
    secret_file: Option<PathBuf>,
) -> Result<crate::jobs::Webhooks, ConfigError> {
    let secret = match secret_file {
        Some(path) => {
            let text = std::fs::read_to_string(&path).map_err(|source| ConfigError::Read {
                path: path.display().to_string(),
                source,
            })?;
            Some(
                crate::jobs::WebhookSecret::from_file_text(&text).map_err(|detail| {
                    ConfigError::Invalid {
                        field: "webhook_secret_file",
                        detail: format!("{}: {detail}", path.display()),
                    }
                })?,
            )
        }
        None => None,
    };
    let allow = allow.map(|l| l.0).unwrap_or_default();
    crate::jobs::Webhooks::new(&allow, secret).map_err(|detail| ConfigError::Invalid {
        field: "webhook_allow",
        detail,
    })
}

/// The settings one layer gives, as figment's dictionary: the unset ones are left out, so that
/// they do not hide a lower layer's.
fn given(layer: &ServeArgs) -> Result<Dict, ConfigError> {
    match Value::serialize(layer).map_err(Box::new)? {
        Value::Dict(_, settings) => Ok(settings
            .into_iter()
            .filter(|(_, v)| !matches!(v, Value::Empty(..)))
            .collect()),
        other => unreachable!("a struct serialises to a dictionary, not {other:?}"),
    }
}

/// Longest accepted `request_timeout_s`, `body_timeout_s`, `header_read_timeout_s`,
/// `shutdown_deadline_s`, `lease_s` and `db_timeout_s`, s.
pub const MAX_REQUEST_TIMEOUT_S: f64 = 86_400.0;

impl ServerConfig {
    /// Flags and environment over the TOML file over the defaults, validated.
    pub fn resolve(args: &ServeArgs) -> Result<Self, ConfigError> {
        let file = match &args.config {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                    path: path.display().to_string(),
                    source,
                })?;
                toml::from_str::<ServeArgs>(&text).map_err(|e| ConfigError::Toml {
                    path: path.display().to_string(),
                    source: Box::new(e),
                })?
            }
            None => ServeArgs::default(),
        };
        let layers = Figment::new()
            .merge(Serialized::defaults(given(&file)?))
            .merge(Serialized::defaults(given(args)?));
        let mut c: Self = layers.extract().map_err(Box::new)?;
        // The settings that name files, read here (flag or environment, else the file).
        let api_keys_file = args.api_keys_file.clone().or(file.api_keys_file);
        let webhook_allow = args.webhook_allow.clone().or(file.webhook_allow);
        let webhook_secret_file = args
            .webhook_secret_file
            .clone()
            .or(file.webhook_secret_file);
        if let Some(path) = api_keys_file {
            c.api_keys.extend(read_keys_file(&path)?);
        }
        c.webhooks = webhooks(webhook_allow, webhook_secret_file)?;
        c.validate()?;
        Ok(c)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let mut seen = std::collections::HashMap::new();
        for (i, entry) in self.api_keys.iter().enumerate() {
            let parsed = ApiKeyEntry::parse(entry).map_err(|detail| ConfigError::Invalid {
                field: "api_keys",
                detail: format!("key {}: {detail}", i + 1),
            })?;
            if let Some(tenant) = seen.insert(parsed.key.clone(), parsed.tenant.clone())
                && tenant != parsed.tenant
            {
                return Err(ConfigError::Invalid {
                    field: "api_keys",
                    detail: format!("key {} is given twice, with two tenants", i + 1),
                });
            }
        }
        let positive = [
            ("max_body_bytes", self.max_body_bytes),
            ("max_routes", self.max_routes),
            ("max_waypoints", self.max_waypoints),
            ("max_runs_per_route", self.max_runs_per_route),
            ("sync_max_runs", self.sync_max_runs),
            ("max_concurrent_sync", self.max_concurrent_sync),
            ("sweep_max_runs", self.sweep_max_runs),
            ("max_queued_jobs", self.max_queued_jobs),
            ("max_queued_site_builds", self.max_queued_site_builds),
            ("job_workers", self.job_workers),
            ("max_site_cells", self.max_site_cells),
            ("max_vehicle_upload_bytes", self.max_vehicle_upload_bytes),
            ("max_queued_vehicle_fits", self.max_queued_vehicle_fits),
            ("site_build_cases", self.site_build_cases),
            ("db_pool_size", self.db_pool_size),
            ("max_connections", self.max_connections),
            ("max_uri_bytes", self.max_uri_bytes),
        ];
        for (field, v) in positive {
            if v == 0 {
                return Err(ConfigError::Invalid {
                    field,
                    detail: "must be at least 1".into(),
                });
            }
        }
        if self.max_waypoints > crate::mission::MAX_ITEMS {
            return Err(ConfigError::Invalid {
                field: "max_waypoints",
                detail: format!(
                    "at most {}: mission files are read up to that many items",
                    crate::mission::MAX_ITEMS
                ),
            });
        }
        if self.max_runs_per_route > crate::sim::RunCount::MAX {
            return Err(ConfigError::Invalid {
                field: "max_runs_per_route",
                detail: format!("at most {}", crate::sim::RunCount::MAX),
            });
        }
        let hours = [
            ("sync_max_flight_hours", self.sync_max_flight_hours),
            ("job_max_flight_hours", self.job_max_flight_hours),
            ("max_run_hours", self.max_run_hours),
        ];
        for (field, v) in hours {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::Invalid {
                    field,
                    detail: format!("{v} must be a positive number of hours"),
                });
            }
        }
        let h = self.min_leg_height_m;
        if !(h.is_finite() && (0.0..=1000.0).contains(&h)) {
            return Err(ConfigError::Invalid {
                field: "min_leg_height_m",
                detail: format!("{h} must be a height in [0, 1000] m"),
            });
        }
        // A day at most: beyond it a synchronous request is a job, and 1e20 s is no Duration.
        let seconds = [
            ("request_timeout_s", self.request_timeout_s),
            ("body_timeout_s", self.body_timeout_s),
            ("header_read_timeout_s", self.header_read_timeout_s),
            ("shutdown_deadline_s", self.shutdown_deadline_s),
            ("lease_s", self.lease_s),
            ("db_timeout_s", self.db_timeout_s),
        ];
        for (field, v) in seconds {
            if !(v.is_finite() && v > 0.0 && v <= MAX_REQUEST_TIMEOUT_S) {
                return Err(ConfigError::Invalid {
                    field,
                    detail: format!(
                        "{v} must be a positive number of seconds, at most {MAX_REQUEST_TIMEOUT_S}"
                    ),
                });
            }
        }
        if self.threads == Some(0) {
            return Err(ConfigError::Invalid {
                field: "threads",
                detail: "must be at least 1".into(),
            });
        }
        for origin in self.cors_origins.iter().filter(|o| *o != "*") {
            check_origin(origin).map_err(|detail| ConfigError::Invalid {
                field: "cors_origins",
                detail: format!("{origin:?}: {detail}"),
            })?;
        }
        Ok(())
    }

    /// PostgreSQL's connection pool.
    pub fn pool(&self) -> PoolSettings {
        PoolSettings {
            max_size: self.db_pool_size,
            timeout: Self::duration(self.db_timeout_s),
        }
    }

    /// The engine's per-request limits.
    pub fn limits(&self) -> crate::assess::Limits {
        crate::assess::Limits {
            max_routes: self.max_routes,
            max_waypoints: self.max_waypoints,
            max_runs_per_route: self.max_runs_per_route,
            max_run_duration_s: self.max_run_hours * 3600.0,
            min_leg_height_m: self.min_leg_height_m,
        }
    }

    /// The address actually bound: without API keys, the loopback interface only.
    pub fn effective_bind(&self) -> SocketAddr {
        if self.api_keys.is_empty() && !self.bind.ip().is_loopback() {
            SocketAddr::from(([127, 0, 0, 1], self.bind.port()))
        } else {
            self.bind
        }
    }
}

impl ServerConfig {
    /// A setting in seconds as a [`std::time::Duration`] (validated settings always convert;
    /// a config built in code saturates instead of panicking).
    pub fn duration(seconds: f64) -> std::time::Duration {
        std::time::Duration::try_from_secs_f64(seconds).unwrap_or(std::time::Duration::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_override_the_file_which_overrides_defaults() {
        let dir = std::env::temp_dir().join(format!("flightrisk-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("c.toml");
        std::fs::write(
            &file,
            "max_routes = 7\nsync_max_runs = 500\napi_keys = [\"k1\"]\nbind = \"0.0.0.0:9000\"\n\
             request_timeout_s = 12\ndb = \"postgres://u:pw@db.internal/jobs\"\n",
        )
        .unwrap();
        let args = ServeArgs {
            config: Some(file.clone()),
            sync_max_runs: Some(900),
            ..Default::default()
        };
        let c = ServerConfig::resolve(&args).unwrap();
        assert_eq!(c.max_routes, 7);
        assert_eq!(c.sync_max_runs, 900);
        assert_eq!(c.api_keys, ["k1"]);
        assert_eq!(c.max_waypoints, ServerConfig::default().max_waypoints);
        assert_eq!(c.effective_bind(), "0.0.0.0:9000".parse().unwrap());
        assert_eq!(
            c.request_timeout_s, 12.0,
            "an integer in the file reads as seconds"
        );
        assert_eq!(c.db.to_string(), "postgres://u:***@db.internal/jobs");
        assert_eq!(c.threads, None, "unset everywhere: the default");
        std::fs::write(&file, "max_rutes = 7\n").unwrap();
        let e = ServerConfig::resolve(&args).unwrap_err().to_string();
        assert!(e.contains("max_rutes"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Keys name their tenant and may be admins; a key alone is a tenant of its own, the same
    /// at every start; a line that is none of the forms, a tenant name that is not one, or a
    /// key given twice with two tenants stops the start, naming the key by its position only.
    #[test]
    fn api_keys_name_their_tenant() {
        let e = ApiKeyEntry::parse("s3cret acme admin").unwrap();
        assert_eq!(
            (e.key.as_str(), e.tenant.as_str(), e.admin),
            ("s3cret", "acme", true)
        );
        let e = ApiKeyEntry::parse("  s3cret\tacme ").unwrap();
        assert_eq!((e.tenant.as_str(), e.admin), ("acme", false));
        let lone = ApiKeyEntry::parse("s3cret").unwrap();
        assert_eq!(lone.tenant, ApiKeyEntry::parse("s3cret").unwrap().tenant);
        assert!(
            lone.tenant.starts_with("key-") && lone.tenant.len() == 16,
            "{}",
            lone.tenant
        );
        assert_ne!(lone.tenant, ApiKeyEntry::parse("other").unwrap().tenant);
        for bad in [
            "",
            "Zq9 Acme",
            "Zq9 acme root",
            "Zq9 acme admin extra",
            "Zq9 a/b",
        ] {
            let why = ApiKeyEntry::parse(bad).unwrap_err();
            assert!(!why.contains("Zq9"), "the key shown: {why}");
        }
        let config = |keys: &[&str]| ServerConfig {
            api_keys: keys.iter().map(|k| k.to_string()).collect(),
            ..Default::default()
        };
        let e = config(&["s3cret acme", "t0p BAD"])
            .validate()
            .unwrap_err()
            .to_string();
        assert!(e.contains("key 2") && !e.contains("t0p"), "{e}");
        let e = config(&["s3cret acme", "s3cret bolt"])
            .validate()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("key 2 is given twice") && !e.contains("s3cret"),
            "{e}"
        );
        config(&["s3cret acme", "s3cret acme", "other"])
            .validate()
            .unwrap();
    }

    /// Lists read the same from a flag, a TOML list and a TOML string.
    #[test]
    fn list_settings_take_every_form() {
        use clap::{Args, FromArgMatches};
        let command = ServeArgs::augment_args(clap::Command::new("serve"));
        let matches = command
            .try_get_matches_from(["serve", "--api-keys", "k1, k2,", "--cors-origins", "*"])
            .unwrap();
        let flags = ServeArgs::from_arg_matches(&matches).unwrap();
        let c = ServerConfig::resolve(&flags).unwrap();
        assert_eq!(
            (c.api_keys, c.cors_origins),
            (vec!["k1".into(), "k2".into()], vec!["*".into()])
        );
        for toml in [
            "cors_origins = [\"https://a.example\", \"https://b.example\"]",
            "cors_origins = \"https://a.example, https://b.example\"",
        ] {
            let file: ServeArgs = toml::from_str(toml).unwrap();
            assert_eq!(
                file.cors_origins.unwrap().0,
                ["https://a.example", "https://b.example"],
                "{toml}"
            );
        }
        let e = toml::from_str::<ServeArgs>("config = \"other.toml\"").unwrap_err();
        assert!(
            e.to_string().contains("config"),
            "the file cannot name another file: {e}"
        );
    }

    #[test]
    fn without_keys_only_loopback_is_bound() {
        let c = ServerConfig {
            bind: "0.0.0.0:8123".parse().unwrap(),
            ..Default::default()
        };
        assert_eq!(c.effective_bind(), "127.0.0.1:8123".parse().unwrap());
    }

    #[test]
    fn nonsense_limits_are_refused() {
        let args = ServeArgs {
            job_workers: Some(0),
            ..Default::default()
        };
        assert!(matches!(
            ServerConfig::resolve(&args),
            Err(ConfigError::Invalid {
                field: "job_workers",
                ..
            })
        ));
        // Found by fuzzing: 1e20 s was accepted and every synchronous request then panicked
        // in Duration::from_secs_f64.
        for t in [1e20, f64::INFINITY, -1.0, 0.0] {
            let args = ServeArgs {
                request_timeout_s: Some(t),
                ..Default::default()
            };
            assert!(
                matches!(
                    ServerConfig::resolve(&args),
                    Err(ConfigError::Invalid {
                        field: "request_timeout_s",
                        ..
                    })
                ),
                "{t}"
            );
        }
    }

    /// Browsers send `Origin: scheme://host[:port]`; an allowed origin written otherwise would
    /// never match, so it stops the start instead of being dropped.
    #[test]
    fn cors_origins_must_be_origins() {
        let resolve = |origins: &str| {
            ServerConfig::resolve(&ServeArgs {
                cors_origins: Some(List(split_list(origins))),
                ..Default::default()
            })
        };
        for good in [
            "*",
            "https://dispatch.example",
            "http://127.0.0.1:3000, https://b.example",
        ] {
            assert!(resolve(good).is_ok(), "{good}");
        }
        for bad in [
            "https://dispatch.example/",
            "https://dispatch.example/app",
            "dispatch.example",
            "https://Dispatch.example",
            "ftp://dispatch.example",
            "https://user@dispatch.example",
            "https://a.example, https://b.example?x=1",
            "https://a.example\u{7f}",
        ] {
            match resolve(bad) {
                Err(ConfigError::Invalid {
                    field: "cors_origins",
                    detail,
                }) => {
                    let named = format!("{:?}", bad.rsplit(", ").next().unwrap());
                    assert!(detail.starts_with(&named), "{bad}: {detail}")
                }
                other => panic!("{bad}: {other:?}"),
            }
        }
    }

    /// The defaults live in `ServerConfig::default()`; the flags' help and the settings table of
    /// docs/deployment.md repeat them for people. This holds both to it: every flag has a row
    /// there, and where the help or the row states a default, it is the one the code uses.
    #[test]
    fn readme_and_flag_help_state_the_real_defaults() {
        use clap::Args;
        let d = ServerConfig::default();
        let defaults: Vec<(&str, String)> = vec![
            ("bind", d.bind.to_string()),
            ("db", d.db.to_string()),
            ("db-pool-size", d.db_pool_size.to_string()),
            ("db-timeout-s", d.db_timeout_s.to_string()),
            ("max-body-bytes", d.max_body_bytes.to_string()),
            ("max-routes", d.max_routes.to_string()),
            ("max-waypoints", d.max_waypoints.to_string()),
            ("max-runs-per-route", d.max_runs_per_route.to_string()),
            ("sync-max-runs", d.sync_max_runs.to_string()),
            ("sync-max-flight-hours", d.sync_max_flight_hours.to_string()),
            ("job-max-flight-hours", d.job_max_flight_hours.to_string()),
            ("max-run-hours", d.max_run_hours.to_string()),
            ("min-leg-height-m", d.min_leg_height_m.to_string()),
            ("max-concurrent-sync", d.max_concurrent_sync.to_string()),
            ("sweep-max-runs", d.sweep_max_runs.to_string()),
            ("max-queued-jobs", d.max_queued_jobs.to_string()),
            (
                "max-queued-site-builds",
                d.max_queued_site_builds.to_string(),
            ),
            ("job-workers", d.job_workers.to_string()),
            (
                "max-concurrent-site-builds",
                d.max_concurrent_site_builds.to_string(),
            ),
            ("max-site-cells", d.max_site_cells.to_string()),
            (
                "max-vehicle-upload-bytes",
                d.max_vehicle_upload_bytes.to_string(),
            ),
            (
                "max-concurrent-vehicle-fits",
                d.max_concurrent_vehicle_fits.to_string(),
            ),
            (
                "max-queued-vehicle-fits",
                d.max_queued_vehicle_fits.to_string(),
            ),
            ("request-timeout-s", d.request_timeout_s.to_string()),
            ("body-timeout-s", d.body_timeout_s.to_string()),
            ("header-read-timeout-s", d.header_read_timeout_s.to_string()),
            ("max-connections", d.max_connections.to_string()),
            ("max-uri-bytes", d.max_uri_bytes.to_string()),
            ("shutdown-deadline-s", d.shutdown_deadline_s.to_string()),
            ("lease-s", d.lease_s.to_string()),
            ("job-retention-s", d.job_retention_s.to_string()),
        ];
        let readme = include_str!("../docs/deployment.md");
        let rows: Vec<&str> = readme.lines().filter(|l| l.starts_with("| `--")).collect();
        let command = ServeArgs::augment_args(clap::Command::new("serve"));
        for arg in command.get_arguments() {
            let Some(flag) = arg.get_long() else { continue };
            if flag == "config" {
                continue;
            }
            let row = rows
                .iter()
                .find(|r| r.contains(&format!("`--{flag}`")))
                .unwrap_or_else(|| {
                    panic!("--{flag} has no row in docs/deployment.md's settings table")
                });
            let Some((_, value)) = defaults.iter().find(|(f, _)| *f == flag) else {
                continue;
            };
            // `| flags | defaults | what |`: the flag's position in the first cell is its
            // default's in the second.
            let cells: Vec<&str> = row.split('|').map(str::trim).collect();
            let position = cells[1]
                .split(", `")
                .position(|f| f.contains(&format!("--{flag}`")))
                .unwrap();
            let stated = cells[2].split(", ").nth(position).unwrap();
            assert_eq!(stated, value, "docs/deployment.md default of --{flag}");
            let help = arg.get_help().map(ToString::to_string).unwrap_or_default();
            if let Some(i) = help.find("Default ") {
                let said = help[i + 8..]
                    .split([' ', '(', ';'])
                    .next()
                    .unwrap()
                    .trim_end_matches('.');
                assert_eq!(said, value, "help of --{flag}: {help}");
            }
        }
    }

    /// The engine's own default limits (for library callers) are the service's.
    #[test]
    fn engine_limits_default_to_the_service_defaults() {
        assert_eq!(
            ServerConfig::default().limits(),
            crate::assess::Limits::default()
        );
    }
}
