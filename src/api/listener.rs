//! The accept loop. `axum::serve` cannot bound a connection's life, so this one serves hyper's
//! HTTP/1 connections itself, with:
//! - a header-read timeout that is also the keep-alive idle limit, one deadline over a whole
//!   request head: the first head is read here, from the accept, and hyper's own timer covers
//!   each next one from the previous response; a client that connects and sends nothing, or
//!   trickles its head, is closed at the deadline (not at twice it, as when the first request
//!   line and the headers had a deadline each);
//! - a cap on open connections: past it a new connection gets a 503 problem and is closed, so
//!   idle clients cannot take every file descriptor; [`PROBE_SLOTS`] more are still read, and
//!   served when their request is a health probe, so `/healthz` and `/readyz` answer under a
//!   connection flood (an orchestrator would otherwise restart a healthy replica); the cap and
//!   its slots are checked against `RLIMIT_NOFILE` at start-up ([`ensure_descriptors`]);
//! - a request-line limit answered with a 414 problem (hyper's own 414 has no body);
//! - a shutdown that stops accepting, lets open connections finish their requests, and abandons
//!   them at the deadline.

use super::problem::ApiError;
use axum::Router;
use axum::response::IntoResponse;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::task::JoinSet;
use tokio::time::Instant;

/// What one connection may hold.
#[derive(Debug, Clone)]
pub struct ConnectionLimits {
    /// Time to receive a request head, counted from the connection's start or the previous
    /// response: the header-read and the idle keep-alive limit at once.
    pub header_read_timeout: Duration,
    /// Connections served at once.
    pub max_connections: usize,
    /// Longest request URI, bytes.
    pub max_uri_bytes: usize,
}

/// Connections being answered with a 503 at once, past the cap; more are dropped unanswered.
const MAX_REJECTING: usize = 64;
/// Connections past the cap whose first request is still read: a health probe (`GET` or
/// `HEAD` of `/healthz` or `/readyz`) is served on it, anything else gets the cap's 503.
pub const PROBE_SLOTS: usize = 8;
/// File descriptors kept for what is not a connection: the listener, the job store and its
/// pool, model, site and log files, solver pipes.
pub const RESERVED_DESCRIPTORS: u64 = 128;

/// File descriptors a server with `max_connections` may hold at once.
pub fn descriptors_needed(max_connections: usize) -> u64 {
    (max_connections + PROBE_SLOTS + MAX_REJECTING) as u64 + RESERVED_DESCRIPTORS
}

/// This process may not open the descriptors its connection cap needs.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "--max-connections {max_connections} needs {needed} file descriptors ({max_connections} connections, {PROBE_SLOTS} probe slots, {MAX_REJECTING} refusals being answered, {RESERVED_DESCRIPTORS} for the store and files), and this process may open {limit}: raise the limit (ulimit -n, systemd LimitNOFILE, compose ulimits) or lower --max-connections"
)]
pub struct DescriptorError {
    pub max_connections: usize,
    pub needed: u64,
    pub limit: u64,
}

/// The soft `RLIMIT_NOFILE` to set for `needed` descriptors, given the current soft and hard
/// limits: `None` when the soft one suffices, `Some(needed)` when the hard one allows raising
/// it, the hard limit as the error when nothing does.
fn soft_limit_for(needed: u64, soft: u64, hard: u64) -> Result<Option<u64>, u64> {
    if soft >= needed {
        Ok(None)
    } else if hard >= needed {
        Ok(Some(needed))
    } else {
        Err(hard)
    }
}

/// Makes sure this process may hold the descriptors `max_connections` needs, raising the soft
/// limit towards the hard one where that is enough (as most servers do; the default soft limit
/// is often 1024), so the cap holds before the kernel refuses an `accept`.
pub fn ensure_descriptors(max_connections: usize) -> Result<(), DescriptorError> {
    let needed = descriptors_needed(max_connections);
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes the struct it is given, which lives for the call.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } != 0 {
        tracing::warn!("cannot read RLIMIT_NOFILE; the connection cap is not checked against it");
        return Ok(());
    }
    let error = |limit| DescriptorError {
        max_connections,
        needed,
        limit,
    };
    match soft_limit_for(needed, lim.rlim_cur, lim.rlim_max).map_err(error)? {
        None => Ok(()),
        Some(soft) => {
            let raised = libc::rlimit {
                rlim_cur: soft,
                rlim_max: lim.rlim_max,
            };
            // SAFETY: setrlimit reads the struct it is given, which lives for the call.
            if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &raised) } != 0 {
                return Err(error(lim.rlim_cur));
            }
            tracing::info!(
                from = lim.rlim_cur,
                to = soft,
                "raised the open-file limit for the connection cap"
            );
            Ok(())
        }
    }
}
/// How long a rejected connection is drained after its answer, so the client reads the answer
/// instead of a reset.
const REJECT_DRAIN: Duration = Duration::from_millis(500);

/// Serves `app` on `listener` until `stop` turns true, then drains open connections for at most
/// `deadline` and drops the rest.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: ConnectionLimits,
    mut stop: watch::Receiver<bool>,
    deadline: Duration,
) {
    let limits = Arc::new(limits);
    let mut open = JoinSet::new();
    let mut probing = JoinSet::new();
    let mut rejecting = JoinSet::new();
    loop {
        let accepted = tokio::select! {
            accepted = listener.accept() => accepted,
            () = stopped(&mut stop) => break,
        };
        while open.try_join_next().is_some() {}
        while probing.try_join_next().is_some() {}
        while rejecting.try_join_next().is_some() {}
        let stream = match accepted {
            Ok((stream, _)) => stream,
            Err(e) => {
                // Out of file descriptors or a reset before accept: back off instead of
                // spinning; the open connections keep being served.
                tracing::warn!(error = %e, "accept failed");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let _ = stream.set_nodelay(true);
        let admit = if open.len() < limits.max_connections {
            Admit::Any
        } else if probing.len() < PROBE_SLOTS {
            Admit::ProbesOnly
        } else {
            metrics::counter!("flightrisk_connections_rejected_total").increment(1);
            if rejecting.len() < MAX_REJECTING {
                let max = limits.max_connections;
                let mut stream = stream;
                rejecting.spawn(async move { refuse_past_the_cap(&mut stream, max).await });
            }
            continue;
        };
        let served = connection(stream, app.clone(), limits.clone(), stop.clone(), admit);
        match admit {
            Admit::Any => open.spawn(served),
            Admit::ProbesOnly => probing.spawn(served),
        };
    }
    drop(listener);
    let drained = tokio::time::timeout(deadline, async {
        while open.join_next().await.is_some() {}
    })
    .await;
    if drained.is_err() {
        tracing::warn!(
            deadline_s = deadline.as_secs_f64(),
            open = open.len(),
            "shutdown deadline passed: abandoning open connections"
        );
        open.abort_all();
    }
    probing.abort_all();
    rejecting.abort_all();
}

/// Resolves once `stop` turns true (or its sender is gone).
async fn stopped(stop: &mut watch::Receiver<bool>) {
    let _ = stop.wait_for(|s| *s).await;
}

/// Which requests a connection is served for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Admit {
    /// Within the cap: every request.
    Any,
    /// On a probe slot past the cap: one health probe, else the cap's 503.
    ProbesOnly,
}

/// One connection: its first request head read and its request line checked here, then hyper.
async fn connection(
    mut stream: TcpStream,
    app: Router,
    limits: Arc<ConnectionLimits>,
    mut stop: watch::Receiver<bool>,
    admit: Admit,
) {
    let first_line = tokio::select! {
        line = read_first_head(&mut stream, &limits) => line,
        // No complete request yet: a shutdown closes the connection instead of waiting for it.
        () = stopped(&mut stop) => return,
    };
    let head = match first_line {
        Ok(head) => head,
        Err(FirstLine::TooLong) => {
            let answer = ApiError::UriTooLong {
                max_bytes: limits.max_uri_bytes,
            };
            let _ = write_answer(&mut stream, answer).await;
            return;
        }
        Err(FirstLine::Gone) => return,
    };
    if admit == Admit::ProbesOnly && !is_health_probe(&head) {
        metrics::counter!("flightrisk_connections_rejected_total").increment(1);
        refuse_past_the_cap(&mut stream, limits.max_connections).await;
        return;
    }
    let io = hyper_util::rt::TokioIo::new(Prefixed {
        head,
        at: 0,
        inner: stream,
    });
    let service = hyper_util::service::TowerToHyperService::new(app);
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        .timer(hyper_util::rt::TokioTimer::new())
        .header_read_timeout(limits.header_read_timeout)
        // A probe slot serves its one probe and is free again.
        .keep_alive(admit == Admit::Any);
    let conn = builder.serve_connection(io, service);
    tokio::pin!(conn);
    let served = tokio::select! {
        served = conn.as_mut() => served,
        () = stopped(&mut stop) => {
            // Finish the request in flight, then close instead of waiting for another.
            conn.as_mut().graceful_shutdown();
            conn.await
        }
    };
    if let Err(e) = served {
        tracing::debug!(error = %e, "connection ended with an error");
    }
}

/// Why a connection's first request head was not handed to hyper.
enum FirstLine {
    /// A request line longer than the URI limit allows.
    TooLong,
    /// Closed, failed, silent past the header-read timeout, or a head past hyper's buffer.
    Gone,
}

/// Largest request head read here: hyper's default read buffer limit, beyond which it would
/// refuse the head too.
const MAX_HEAD_BYTES: usize = 8192 + 4096 * 100;

/// Reads the first request head (RFC 9112 §2.2 lets empty lines precede it) within the
/// header-read timeout from the accept, checking the request line's length as soon as it is
/// complete, and returns everything read; the bytes go to hyper unchanged, which finds the
/// head complete and starts no timer of its own for it.
async fn read_first_head(
    stream: &mut TcpStream,
    limits: &ConnectionLimits,
) -> Result<Vec<u8>, FirstLine> {
    let until = Instant::now() + limits.header_read_timeout;
    // Method, spaces and version around the URI: generous, as methods are any token.
    let max_line = limits.max_uri_bytes.saturating_add(64);
    let mut head = Vec::with_capacity(1024);
    let mut chunk = [0u8; 4096];
    let mut line_checked = false;
    loop {
        let n = match tokio::time::timeout_at(until, stream.read(&mut chunk)).await {
            Ok(Ok(n)) if n > 0 => n,
            _ => return Err(FirstLine::Gone),
        };
        let before = head.len();
        head.extend_from_slice(&chunk[..n]);
        let start = head
            .iter()
            .position(|&b| b != b'\r' && b != b'\n')
            .unwrap_or(head.len());
        let request = &head[start..];
        // Only the new bytes and the three before them can complete the head.
        let fresh = &request[before
            .saturating_sub(3)
            .saturating_sub(start)
            .min(request.len())..];
        if !line_checked {
            match request.iter().position(|&b| b == b'\n') {
                Some(end) if uri_len(&request[..end]) > limits.max_uri_bytes => {
                    return Err(FirstLine::TooLong);
                }
                Some(_) => line_checked = true,
                None if request.len() > max_line => return Err(FirstLine::TooLong),
                None => continue,
            }
        }
        if head_complete(fresh) {
            return Ok(head);
        }
        if head.len() > MAX_HEAD_BYTES {
            return Err(FirstLine::Gone);
        }
    }
}

/// Whether `bytes` (of a head, after its leading empty lines) hold the empty line that ends it.
fn head_complete(bytes: &[u8]) -> bool {
    bytes.windows(4).any(|w| w == b"\r\n\r\n") || bytes.windows(2).any(|w| w == b"\n\n")
}

/// Length of the request target in `METHOD SP target SP version`.
fn uri_len(line: &[u8]) -> usize {
    let mut parts = line.split(|&b| b == b' ');
    parts.next();
    parts.next().map_or(0, <[u8]>::len)
}

/// Whether the head's request is a health probe: `GET` or `HEAD` of `/healthz` or `/readyz`
/// (a query string allowed), after the empty lines RFC 9112 lets precede it.
fn is_health_probe(head: &[u8]) -> bool {
    let start = head
        .iter()
        .position(|&b| b != b'\r' && b != b'\n')
        .unwrap_or(head.len());
    let line = head[start..].split(|&b| b == b'\n').next().unwrap_or(&[]);
    let mut parts = line.split(|&b| b == b' ');
    let (method, target) = (parts.next().unwrap_or(&[]), parts.next().unwrap_or(&[]));
    let path = target.split(|&b| b == b'?').next().unwrap_or(&[]);
    matches!(method, b"GET" | b"HEAD") && matches!(path, b"/healthz" | b"/readyz")
}

/// The cap's 503, then a short drain so that the client reads it instead of a reset; the
/// connection closes when the caller drops it.
async fn refuse_past_the_cap(stream: &mut TcpStream, max_connections: usize) {
    let answer = ApiError::TooManyConnections { max_connections };
    if write_answer(stream, answer).await.is_ok() {
        let mut sink = [0u8; 4096];
        let _ = tokio::time::timeout(REJECT_DRAIN, async {
            while matches!(stream.read(&mut sink).await, Ok(n) if n > 0) {}
        })
        .await;
    }
}

/// Writes `answer` as a complete HTTP/1.1 response that closes the connection.
async fn write_answer(stream: &mut TcpStream, answer: ApiError) -> std::io::Result<()> {
    let response = answer.into_response();
    let (parts, body) = response.into_parts();
    let body = axum::body::to_bytes(body, usize::MAX)
        .await
        .map_err(std::io::Error::other)?;
    let reason = parts.status.canonical_reason().unwrap_or("");
    let mut out = format!("HTTP/1.1 {} {reason}\r\n", parts.status.as_u16()).into_bytes();
    for (name, value) in &parts.headers {
        out.extend_from_slice(name.as_str().as_bytes());
        out.extend_from_slice(b": ");
        out.extend_from_slice(value.as_bytes());
        out.extend_from_slice(b"\r\n");
    }
    out.extend_from_slice(
        format!(
            "content-length: {}\r\nconnection: close\r\n\r\n",
            body.len()
        )
        .as_bytes(),
    );
    out.extend_from_slice(&body);
    tokio::time::timeout(REJECT_DRAIN, async {
        stream.write_all(&out).await?;
        stream.shutdown().await
    })
    .await
    .map_err(std::io::Error::other)?
}

/// A stream whose first bytes were already read: they are served again before the rest.
struct Prefixed {
    head: Vec<u8>,
    at: usize,
    inner: TcpStream,
}

impl AsyncRead for Prefixed {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let this = &mut *self;
        if this.at < this.head.len() {
            let n = buf.remaining().min(this.head.len() - this.at);
            buf.put_slice(&this.head[this.at..this.at + n]);
            this.at += n;
            if this.at == this.head.len() {
                this.head = Vec::new();
                this.at = 0;
            }
            return Poll::Ready(Ok(()));
        }
        Pin::new(&mut this.inner).poll_read(cx, buf)
    }
}

impl AsyncWrite for Prefixed {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_uri_is_the_middle_of_the_request_line() {
        assert_eq!(uri_len(b"GET /v1/jobs?limit=5 HTTP/1.1\r"), 16);
        assert_eq!(uri_len(b"GET"), 0);
    }

    #[test]
    fn health_probes_are_get_or_head_of_healthz_or_readyz() {
        for probe in [
            &b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"[..],
            b"\r\nHEAD /readyz?verbose=1 HTTP/1.1\r\n\r\n",
        ] {
            assert!(is_health_probe(probe), "{}", String::from_utf8_lossy(probe));
        }
        for other in [
            &b"GET /v1/models HTTP/1.1\r\n\r\n"[..],
            b"POST /healthz HTTP/1.1\r\n\r\n",
            b"GET /healthzz HTTP/1.1\r\n\r\n",
            b"GET",
            b"",
        ] {
            assert!(
                !is_health_probe(other),
                "{}",
                String::from_utf8_lossy(other)
            );
        }
    }

    /// The soft limit is kept when it suffices, raised to what is needed when the hard limit
    /// allows, and the hard limit is the error otherwise; the default cap needs 712.
    #[test]
    fn the_descriptor_limit_is_kept_raised_or_refused() {
        let needed = descriptors_needed(512);
        assert_eq!(needed, 512 + 8 + 64 + 128);
        assert_eq!(soft_limit_for(needed, 1024, 4096), Ok(None));
        assert_eq!(soft_limit_for(needed, 256, 4096), Ok(Some(needed)));
        assert_eq!(soft_limit_for(needed, 256, u64::MAX), Ok(Some(needed)));
        assert_eq!(soft_limit_for(needed, 256, 512), Err(512));
        let message = DescriptorError {
            max_connections: 512,
            needed,
            limit: 512,
        }
        .to_string();
        assert!(
            message.contains("needs 712 file descriptors") && message.contains("may open 512"),
            "{message}"
        );
    }

    #[tokio::test]
    async fn a_prefixed_stream_serves_the_head_then_the_rest() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let client = tokio::spawn(async move {
            let mut s = TcpStream::connect(addr).await.unwrap();
            s.write_all(b"world").await.unwrap();
        });
        let (inner, _) = listener.accept().await.unwrap();
        let mut p = Prefixed {
            head: b"hello ".to_vec(),
            at: 0,
            inner,
        };
        let mut got = String::new();
        p.read_to_string(&mut got).await.unwrap();
        assert_eq!(got, "hello world");
        client.await.unwrap();
    }
}
