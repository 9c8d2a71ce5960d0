//! Webhooks: a job's `callback_url` is POSTed once the job is final (successful, failed or
//! dismissed), signed with HMAC-SHA256 over the body, retried with backoff, and only to URLs
//! the server's allow-list names.
//!
//! Durability: the webhook is stored with its job, and a delivery is claimed under a lease like
//! a job, so a process that dies between the job's end and the POST (or during it) leaves it to
//! the next process or replica. Delivery is at least once: a POST answered just before a crash
//! is made again, with the same `Flightrisk-Delivery` id for the receiver to deduplicate on.
//!
//! Plain HTTP only: the build links no TLS (an allow-list entry with `https` is refused at
//! start-up, naming the setting); a receiver across the internet sits behind an egress proxy
//! or a TLS-terminating sidecar on the allowed address.

use super::JobRunner;
use crate::store::{CallbackAttempt, CallbackRecord, JobRecord};
use axum::http::{HeaderValue, Method, Request, Uri, header};
use hmac::{KeyInit, Mac};
use std::sync::Arc;
use std::time::Duration;

/// One POST (connecting included) may take this long before it counts as failed.
pub const POST_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a process holds a webhook it is POSTing; past it another may try (its holder
/// crashed). Longer than a POST may take, so a slow receiver is not sent the same twice.
const DELIVERY_LEASE_MS: i64 = 3 * POST_TIMEOUT.as_millis() as i64;
/// Attempts before a webhook is given up on: about 5.5 h of retries.
pub const MAX_ATTEMPTS: i64 = 12;
/// Wait after the first failed attempt; it triples after each, up to [`RETRY_MAX`].
const RETRY_FIRST: Duration = Duration::from_secs(5);
const RETRY_MAX: Duration = Duration::from_secs(3600);
/// Webhooks POSTed at once by this process.
const IN_FLIGHT: usize = 8;
/// Longest `callback_url`, bytes.
pub const MAX_URL_BYTES: usize = 2048;
/// Shortest signing secret, bytes.
pub const MIN_SECRET_BYTES: usize = 32;

/// The signing secret; never printed.
#[derive(Clone, PartialEq, Eq)]
pub struct WebhookSecret(Vec<u8>);

impl WebhookSecret {
    /// The secret as a file holds it (a trailing newline is not part of it).
    pub fn from_file_text(text: &str) -> Result<Self, String> {
        let secret = text.trim_end_matches(['\n', '\r']);
        if secret.len() < MIN_SECRET_BYTES {
            return Err(format!(
                "the secret is {} bytes; at least {MIN_SECRET_BYTES} are needed",
                secret.len()
            ));
        }
        Ok(Self(secret.as_bytes().to_vec()))
    }

    /// `sha256=` and the hex HMAC-SHA256 of `body` under this secret (GitHub's form).
    pub fn sign(&self, body: &[u8]) -> String {
        let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(&self.0)
            .expect("HMAC takes a key of any length");
        mac.update(body);
        let digest = mac.finalize().into_bytes();
        format!("sha256={}", hex::encode(digest))
    }
}

impl std::fmt::Debug for WebhookSecret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("WebhookSecret(***)")
    }
}

/// An absolute `http://` URL as webhooks use it: host, port, path and query.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HttpUrl {
    /// Lower case; an IPv6 literal without its brackets.
    host: String,
    port: u16,
    /// `host:port` as the URL wrote it, for the `Host` header.
    authority: String,
    /// The path (at least `/`) and the query, if any.
    path_and_query: String,
}

impl HttpUrl {
    /// `text` read strictly: `http` only, a host, no user name or password, no fragment, no
    /// `.` or `..` path segments (a prefix check must mean what it says).
    pub fn parse(text: &str) -> Result<Self, String> {
        if text.len() > MAX_URL_BYTES {
            return Err(format!("{} bytes; at most {MAX_URL_BYTES}", text.len()));
        }
        let uri: Uri = text
            .parse()
            .map_err(|e| format!("'{text}' is not a URL: {e}"))?;
        match uri.scheme_str() {
            Some("http") => {}
            Some("https") => {
                return Err(format!(
                    "'{text}': this server posts webhooks over plain HTTP only (it links no \
                     TLS); use an http:// address, e.g. a TLS-terminating proxy's"
                ));
            }
            _ => return Err(format!("'{text}' is not an absolute http:// URL")),
        }
        let authority = uri
            .authority()
            .ok_or_else(|| format!("'{text}' has no host"))?;
        if authority.as_str().contains('@') {
            return Err(format!("'{text}': a user name or password is not allowed"));
        }
        let host = authority
            .host()
            .trim_matches(['[', ']'])
            .to_ascii_lowercase();
        if host.is_empty() {
            return Err(format!("'{text}' has no host"));
        }
        let path_and_query = uri.path_and_query().map_or("/", |p| p.as_str()).to_string();
        let dotted = uri.path().split('/').any(|segment| {
            let s = segment.to_ascii_lowercase().replace("%2e", ".");
            s == "." || s == ".."
        });
        if dotted {
            return Err(format!(
                "'{text}': '.' and '..' path segments are not allowed"
            ));
        }
        Ok(Self {
            host,
            port: authority.port_u16().unwrap_or(80),
            authority: authority.as_str().to_string(),
            path_and_query,
        })
    }

    fn path(&self) -> &str {
        self.path_and_query
            .split_once('?')
            .map_or(self.path_and_query.as_str(), |(p, _)| p)
    }

    /// Whether `self` lies under the allow-list entry `prefix`: the same host and port, and
    /// the path equal to the prefix's or below it at a `/`.
    fn is_under(&self, prefix: &HttpUrl) -> bool {
        let (path, allowed) = (self.path(), prefix.path());
        let below = path == allowed
            || allowed.ends_with('/') && path.starts_with(allowed)
            || path
                .strip_prefix(allowed)
                .is_some_and(|rest| rest.starts_with('/'));
        self.host == prefix.host && self.port == prefix.port && below
    }
}

/// The server's webhook settings: where it may POST, and how it signs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Webhooks {
    allow: Vec<HttpUrl>,
    secret: Option<WebhookSecret>,
}

impl Webhooks {
    /// Settings from the allow-list's URL prefixes and the secret; an entry that is not a
    /// usable prefix (not `http`, a query) is refused with the reason.
    pub fn new(allow: &[String], secret: Option<WebhookSecret>) -> Result<Self, String> {
        let allow = allow
            .iter()
            .map(|entry| {
                let url = HttpUrl::parse(entry)?;
                if url.path_and_query.contains('?') {
                    return Err(format!("'{entry}': a prefix has no query"));
                }
                Ok(url)
            })
            .collect::<Result<Vec<_>, String>>()?;
        if !allow.is_empty() && secret.is_none() {
            return Err("webhooks are allowed but no secret signs them".into());
        }
        Ok(Self { allow, secret })
    }

    /// Whether this server sends webhooks at all.
    pub fn enabled(&self) -> bool {
        !self.allow.is_empty() && self.secret.is_some()
    }

    /// `url` as a job's `callback_url`: parsed, and under an allow-list entry.
    pub fn check(&self, url: &str) -> Result<HttpUrl, String> {
        if !self.enabled() {
            return Err(
                "this server sends no webhooks (its webhook_allow list is empty); poll the job's status instead"
                    .into(),
            );
        }
        let parsed = HttpUrl::parse(url)?;
        if !self.allow.iter().any(|prefix| parsed.is_under(prefix)) {
            return Err(format!(
                "'{url}' is not under any of this server's webhook_allow prefixes"
            ));
        }
        Ok(parsed)
    }

    /// One signed POST of `body` to `url`; the response's status, or why there was none.
    async fn post(&self, url: &HttpUrl, delivery_id: &str, body: String) -> Result<u16, String> {
        let secret = self.secret.as_ref().ok_or("no secret to sign with")?;
        let request = Request::builder()
            .method(Method::POST)
            .uri(url.path_and_query.as_str())
            .header(header::HOST, url.authority.as_str())
            .header(header::CONTENT_TYPE, "application/json")
            .header(
                header::USER_AGENT,
                concat!("flightrisk/", env!("CARGO_PKG_VERSION")),
            )
            .header("flightrisk-event", "job.finished")
            .header("flightrisk-delivery", delivery_id)
            .header(
                "flightrisk-signature-256",
                HeaderValue::from_str(&secret.sign(body.as_bytes())).map_err(|e| e.to_string())?,
            )
            .body(axum::body::Body::from(body))
            .map_err(|e| format!("cannot build the request: {e}"))?;
        let exchange = async {
            let stream = tokio::net::TcpStream::connect((url.host.as_str(), url.port))
                .await
                .map_err(|e| format!("cannot connect to {}: {e}", url.authority))?;
            let (mut sender, connection) =
                hyper::client::conn::http1::handshake(hyper_util::rt::TokioIo::new(stream))
                    .await
                    .map_err(|e| format!("HTTP handshake with {}: {e}", url.authority))?;
            let connection = tokio::spawn(connection);
            let answer = sender.send_request(request).await;
            connection.abort();
            answer
                .map(|r| r.status().as_u16())
                .map_err(|e| format!("no answer from {}: {e}", url.authority))
        };
        tokio::time::timeout(POST_TIMEOUT, exchange)
            .await
            .unwrap_or_else(|_| Err(format!("no answer within {} s", POST_TIMEOUT.as_secs())))
    }
}

/// Writes the body of a finished job's webhook.
pub type RenderWebhook = Arc<dyn Fn(&JobRecord) -> String + Send + Sync>;

/// How long to wait after the `attempts`-th failed attempt.
pub fn retry_delay(attempts: i64) -> Duration {
    let factor = 3u32.saturating_pow(attempts.saturating_sub(1).clamp(0, 20) as u32);
    RETRY_FIRST.saturating_mul(factor).min(RETRY_MAX)
}

/// What one attempt's outcome means for the webhook: delivered on a 2xx; otherwise retried,
/// until the last attempt. Redirects are not followed (they could lead off the allow-list).
fn judge(outcome: Result<u16, String>, attempts_before: i64) -> CallbackAttempt {
    let error = match outcome {
        Ok(status) if (200..300).contains(&status) => return CallbackAttempt::Delivered,
        Ok(status) if (300..400).contains(&status) => {
            format!("HTTP {status}: redirects are not followed")
        }
        Ok(status) => format!("HTTP {status}"),
        Err(e) => e,
    };
    let attempts = attempts_before + 1;
    if attempts >= MAX_ATTEMPTS {
        CallbackAttempt::GiveUp {
            error: format!("{error} (attempt {attempts} of {MAX_ATTEMPTS}; given up)"),
        }
    } else {
        CallbackAttempt::Retry {
            error,
            retry_in_ms: retry_delay(attempts).as_millis() as i64,
        }
    }
}

impl JobRunner {
    /// Delivers due webhooks until shutdown, up to 8 at once; `render` writes each
    /// one's body. Nothing runs where `webhooks` is disabled (another replica may deliver).
    pub fn spawn_webhooks(
        self: &Arc<Self>,
        webhooks: Arc<Webhooks>,
        render: RenderWebhook,
    ) -> Option<tokio::task::JoinHandle<()>> {
        if !webhooks.enabled() {
            return None;
        }
        let me = self.clone();
        Some(tokio::spawn(async move {
            let slots = Arc::new(tokio::sync::Semaphore::new(IN_FLIGHT));
            let mut stop = me.stop.subscribe();
            while !me.stopping() {
                let Ok(slot) = slots.clone().acquire_owned().await else {
                    return;
                };
                match me.store.claim_callback(&me.owner, DELIVERY_LEASE_MS).await {
                    Ok(Some((callback, job))) => {
                        let (me, webhooks, render) = (me.clone(), webhooks.clone(), render.clone());
                        tokio::spawn(async move {
                            me.attempt(&webhooks, &render, callback, job).await;
                            drop(slot);
                        });
                        continue;
                    }
                    Ok(None) => {}
                    Err(e) => tracing::warn!(error = %e, "cannot look for due webhooks"),
                }
                drop(slot);
                tokio::select! {
                    _ = me.notify_webhooks.notified() => {}
                    _ = tokio::time::sleep(super::POLL_PERIOD) => {}
                    _ = stop.changed() => {}
                }
            }
        }))
    }

    /// Wakes the webhook deliverer: a job just became final here.
    pub fn webhook_due(&self) {
        self.notify_webhooks.notify_one();
    }

    /// One attempt at a claimed webhook, recorded.
    #[tracing::instrument(skip_all, fields(job_id = %callback.job_id, attempt = callback.attempts + 1))]
    async fn attempt(
        &self,
        webhooks: &Webhooks,
        render: &RenderWebhook,
        callback: CallbackRecord,
        job: JobRecord,
    ) {
        let outcome = match webhooks.check(&callback.url) {
            Ok(url) => judge(
                webhooks.post(&url, &job.id, render(&job)).await,
                callback.attempts,
            ),
            // The settings changed since the job was accepted.
            Err(e) => CallbackAttempt::GiveUp {
                error: format!("no longer allowed: {e}"),
            },
        };
        let word = match &outcome {
            CallbackAttempt::Delivered => "delivered",
            CallbackAttempt::Retry { .. } => "retry",
            CallbackAttempt::GiveUp { .. } => "failed",
        };
        metrics::counter!("flightrisk_webhook_attempts_total", "outcome" => word).increment(1);
        match &outcome {
            CallbackAttempt::Delivered => tracing::info!("webhook delivered"),
            CallbackAttempt::Retry { error, retry_in_ms } => {
                tracing::warn!(%error, retry_in_s = *retry_in_ms as f64 / 1000.0, "webhook not delivered; retrying")
            }
            CallbackAttempt::GiveUp { error } => {
                tracing::error!(%error, "webhook given up on")
            }
        }
        let id = callback.job_id.clone();
        let recorded = self
            .until_stored("the webhook's attempt", || {
                self.store
                    .record_callback_attempt(&id, &self.owner, outcome.clone())
            })
            .await;
        match recorded {
            Ok(true) => {}
            Ok(false) => {
                tracing::warn!("webhook attempt not recorded: another process holds it now")
            }
            Err(e) => tracing::error!(error = %e, "cannot record the webhook's attempt"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn allow(entries: &[&str]) -> Webhooks {
        let secret = WebhookSecret::from_file_text(&"s".repeat(32)).unwrap();
        let entries: Vec<String> = entries.iter().map(|e| e.to_string()).collect();
        Webhooks::new(&entries, Some(secret)).unwrap()
    }

    #[test]
    fn only_urls_under_an_allowed_prefix_pass() {
        let w = allow(&["http://127.0.0.1:9000/hooks", "http://Dispatch.internal/"]);
        for ok in [
            "http://127.0.0.1:9000/hooks",
            "http://127.0.0.1:9000/hooks/job?tag=1",
            "http://dispatch.internal/anything",
            "http://DISPATCH.internal:80/x",
        ] {
            assert!(w.check(ok).is_ok(), "{ok}: {:?}", w.check(ok));
        }
        for (bad, why) in [
            ("http://127.0.0.1:9000/hooksx", "not under"),
            ("http://127.0.0.1:9001/hooks", "not under"),
            ("http://127.0.0.1:9000/", "not under"),
            ("http://127.0.0.1:9000/hooks/../admin", "'..'"),
            ("http://127.0.0.1:9000/hooks/%2E%2e/admin", "'..'"),
            ("http://user:pw@dispatch.internal/x", "password"),
            ("http://dispatch.internal@evil.example/x", "password"),
            ("https://dispatch.internal/x", "plain HTTP only"),
            ("ftp://dispatch.internal/x", "absolute http://"),
            ("/relative", "absolute http://"),
            ("not a url", "not a URL"),
        ] {
            let e = w.check(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
        let long = format!("http://dispatch.internal/{}", "a".repeat(MAX_URL_BYTES));
        assert!(w.check(&long).unwrap_err().contains("at most 2048"));
    }

    #[test]
    fn a_server_without_an_allow_list_refuses_every_callback() {
        let e = Webhooks::default().check("http://127.0.0.1/x").unwrap_err();
        assert!(e.contains("sends no webhooks"), "{e}");
        let e = Webhooks::new(&["http://127.0.0.1/".into()], None).unwrap_err();
        assert!(e.contains("no secret"), "{e}");
        let e = Webhooks::new(&["http://127.0.0.1/?q=1".into()], None).unwrap_err();
        assert!(e.contains("no query"), "{e}");
        let e = WebhookSecret::from_file_text("short\n").unwrap_err();
        assert!(e.contains("at least 32"), "{e}");
        assert_eq!(
            format!(
                "{:?}",
                WebhookSecret::from_file_text(&"x".repeat(40)).unwrap()
            ),
            "WebhookSecret(***)"
        );
    }

    /// RFC 4231 test case 2 (key "Jefe"): the signature is the standard HMAC-SHA256.
    #[test]
    fn the_signature_is_hmac_sha256_of_the_body() {
        let secret = WebhookSecret(b"Jefe".to_vec());
        assert_eq!(
            secret.sign(b"what do ya want for nothing?"),
            "sha256=5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"
        );
    }

    #[test]
    fn retries_back_off_then_give_up() {
        let delays: Vec<u64> = (1..=8).map(|n| retry_delay(n).as_secs()).collect();
        assert_eq!(delays, [5, 15, 45, 135, 405, 1215, 3600, 3600]);
        assert_eq!(judge(Ok(204), 0), CallbackAttempt::Delivered);
        let CallbackAttempt::Retry { error, retry_in_ms } = judge(Ok(302), 0) else {
            panic!()
        };
        assert!(error.contains("redirects are not followed"), "{error}");
        assert_eq!(retry_in_ms, 5000);
        let CallbackAttempt::GiveUp { error } = judge(Err("refused".into()), MAX_ATTEMPTS - 1)
        else {
            panic!()
        };
        assert!(error.contains("attempt 12 of 12"), "{error}");
    }
}
