//! A webhook receiver on the loopback: it records every POST it gets and answers each with the
//! next status of its script (the last one from then on), as a dispatcher's endpoint would.

use axum::body::Bytes;
use axum::http::{HeaderMap, StatusCode, Uri};
use hmac::{KeyInit, Mac};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The secret the tests' servers sign with (at least 32 bytes).
pub const SECRET: &str = "test-webhook-secret-0123456789abcdef";

/// One POST as it arrived.
#[derive(Debug, Clone)]
pub struct Received {
    /// Path and query.
    pub target: String,
    pub headers: HeaderMap,
    pub body: Bytes,
}

impl Received {
    pub fn header(&self, name: &str) -> &str {
        self.headers
            .get(name)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
    }

    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).unwrap()
    }
}

pub struct Receiver {
    /// `http://127.0.0.1:port`.
    pub base: String,
    got: Arc<Mutex<Vec<Received>>>,
    task: tokio::task::JoinHandle<()>,
}

impl Receiver {
    /// Listens on an ephemeral port.
    pub async fn start(script: &[u16]) -> Self {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        Self::serve(listener, script)
    }

    /// Listens on `port` (one a server was told about while nothing listened there).
    pub async fn start_on(port: u16, script: &[u16]) -> Self {
        let listener = tokio::net::TcpListener::bind(("127.0.0.1", port))
            .await
            .unwrap();
        Self::serve(listener, script)
    }

    fn serve(listener: tokio::net::TcpListener, script: &[u16]) -> Self {
        let base = format!("http://{}", listener.local_addr().unwrap());
        let got: Arc<Mutex<Vec<Received>>> = Arc::default();
        let (log, script) = (got.clone(), script.to_vec());
        let handler = move |uri: Uri, headers: HeaderMap, body: Bytes| {
            let (log, script) = (log.clone(), script.clone());
            async move {
                let mut log = log.lock().unwrap();
                let status = script[log.len().min(script.len() - 1)];
                log.push(Received {
                    target: uri.to_string(),
                    headers,
                    body,
                });
                StatusCode::from_u16(status).unwrap()
            }
        };
        let app = axum::Router::new().fallback(axum::routing::post(handler));
        let task = tokio::spawn(async move {
            axum::serve(listener, app).await.unwrap();
        });
        Self { base, got, task }
    }

    /// What arrived so far.
    pub fn received(&self) -> Vec<Received> {
        self.got.lock().unwrap().clone()
    }

    /// Waits until `n` POSTs have arrived (or `within` passes); what arrived.
    pub async fn wait_for(&self, n: usize, within: Duration) -> Vec<Received> {
        let deadline = Instant::now() + within;
        while self.got.lock().unwrap().len() < n && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        self.received()
    }
}

impl Drop for Receiver {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// Whether `signature` (`sha256=<hex>`) is the HMAC-SHA256 of `body` under `secret`, checked
/// as a receiver would, with the hmac crate and a constant-time comparison.
pub fn signed_by(secret: &str, body: &[u8], signature: &str) -> bool {
    let Some(hex) = signature.strip_prefix("sha256=") else {
        return false;
    };
    let Some(bytes) = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(hex.get(i..i + 2)?, 16).ok())
        .collect::<Option<Vec<u8>>>()
    else {
        return false;
    };
    let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(secret.as_bytes()).unwrap();
    mac.update(body);
    mac.verify_slice(&bytes).is_ok()
}

/// A server's webhook settings: POSTs allowed under `prefix`, signed with [`SECRET`].
pub fn allowing(prefix: &str) -> flightrisk::jobs::Webhooks {
    let secret = flightrisk::jobs::WebhookSecret::from_file_text(SECRET).unwrap();
    flightrisk::jobs::Webhooks::new(&[prefix.to_string()], Some(secret)).unwrap()
}
