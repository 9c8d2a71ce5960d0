//! Bearer API keys and the tenants they belong to. Keys are compared through their SHA-256
//! digests with a constant-time equality, so neither a key's bytes nor its length leak through
//! timing. A key makes and sees its tenant's jobs only; another tenant's job is a 404, as if it
//! did not exist. An admin key sees every job.

use super::problem::ApiError;
use crate::config::ApiKeyEntry;
use axum::extract::{Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};
use std::sync::Arc;
use subtle::ConstantTimeEq;

/// Who is calling, as the key says: whose jobs it makes and sees. Put in every request's
/// extensions by [`require_key`].
#[derive(Debug, Clone, PartialEq)]
pub struct Caller {
    tenant: Option<Arc<str>>,
    admin: bool,
}

impl Caller {
    /// A caller of a server without keys: every job is everyone's.
    pub fn open() -> Self {
        Self {
            tenant: None,
            admin: true,
        }
    }

    /// The tenant its new jobs are stored under; none without keys.
    pub fn tenant(&self) -> Option<&str> {
        self.tenant.as_deref()
    }

    /// Whether a job of `owner` is its to see: its tenant's, or any for an admin key (and
    /// without keys).
    pub fn sees(&self, owner: Option<&str>) -> bool {
        self.admin || owner == self.tenant()
    }

    /// Whether it may change what every tenant shares (delete a vehicle): an admin key, or
    /// anyone on a server without keys.
    pub fn is_admin(&self) -> bool {
        self.admin
    }

    /// The tenant its listings are limited to; none for an admin key (and without keys).
    pub fn listing(&self) -> Option<String> {
        (!self.admin)
            .then(|| self.tenant().map(String::from))
            .flatten()
    }
}

/// Digests of the accepted keys with their caller; empty means authentication is off.
#[derive(Clone, Default)]
pub struct ApiKeys(Arc<Vec<([u8; 32], Caller)>>);

impl ApiKeys {
    /// From validated entries (`KEY [TENANT [admin]]`, [`ApiKeyEntry`]); one that does not
    /// parse is left out.
    pub fn new(entries: &[String]) -> Self {
        Self(Arc::new(
            entries
                .iter()
                .filter_map(|e| ApiKeyEntry::parse(e).ok())
                .map(|e| {
                    let caller = Caller {
                        tenant: Some(e.tenant.into()),
                        admin: e.admin,
                    };
                    (Sha256::digest(e.key.as_bytes()).into(), caller)
                })
                .collect(),
        ))
    }

    pub fn is_enabled(&self) -> bool {
        !self.0.is_empty()
    }

    /// The caller `presented` is the key of, if any (every key is compared, match or not).
    pub fn caller_of(&self, presented: &str) -> Option<Caller> {
        let d: [u8; 32] = Sha256::digest(presented.as_bytes()).into();
        let mut found = None;
        for (key, caller) in self.0.iter() {
            if bool::from(key.ct_eq(&d)) {
                found = Some(caller.clone());
            }
        }
        found
    }
}

/// Paths open without a key: probes and the API description.
fn is_public(path: &str) -> bool {
    matches!(path, "/healthz" | "/readyz" | "/openapi.json") || path.starts_with("/docs")
}

/// Refuses requests without a valid `Authorization: Bearer` key when keys are configured.
/// Without keys, every request is an open [`Caller`]'s.
pub async fn require_key(State(keys): State<ApiKeys>, mut req: Request, next: Next) -> Response {
    if !keys.is_enabled() {
        req.extensions_mut().insert(Caller::open());
        return next.run(req).await;
    }
    if is_public(req.uri().path()) {
        return next.run(req).await;
    }
    let caller = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(bearer_token)
        .and_then(|k| keys.caller_of(k));
    match caller {
        Some(caller) => {
            req.extensions_mut().insert(caller);
            next.run(req).await
        }
        None => ApiError::Unauthorized.into_response(),
    }
}

/// The token of an `Authorization: Bearer <token>` value; the scheme name is case-insensitive
/// (RFC 9110 section 11.1).
fn bearer_token(value: &str) -> Option<&str> {
    let (scheme, token) = value.trim_start().split_once(' ')?;
    scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bearer_scheme_is_case_insensitive() {
        for v in ["Bearer k1", "bearer k1", "BEARER  k1 ", "bEaReR k1"] {
            assert_eq!(bearer_token(v), Some("k1"), "{v}");
        }
        assert_eq!(bearer_token("Basic k1"), None);
        assert_eq!(bearer_token("Bearerk1"), None);
    }

    #[test]
    fn accepts_only_configured_keys_each_with_its_caller() {
        let keys = ApiKeys::new(&[
            "alpha".into(),
            "beta-key acme".into(),
            "root ops admin".into(),
        ]);
        let alpha = keys.caller_of("alpha").unwrap();
        assert!(alpha.tenant().unwrap().starts_with("key-") && !alpha.admin);
        let beta = keys.caller_of("beta-key").unwrap();
        assert_eq!(
            (beta.tenant(), beta.listing()),
            (Some("acme"), Some("acme".into()))
        );
        assert!(beta.sees(Some("acme")) && !beta.sees(Some("other")) && !beta.sees(None));
        let root = keys.caller_of("root").unwrap();
        assert_eq!((root.tenant(), root.listing()), (Some("ops"), None));
        assert!(root.sees(Some("acme")) && root.sees(None));
        for wrong in ["alph", "", "alpha ", "beta-key acme", "acme"] {
            assert!(keys.caller_of(wrong).is_none(), "{wrong}");
        }
        assert!(!ApiKeys::default().is_enabled());
        let open = Caller::open();
        assert!(open.sees(Some("acme")) && open.tenant().is_none() && open.listing().is_none());
    }
}
