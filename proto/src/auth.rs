//! The shared token: a worker presents it on every call as `authorization: Bearer TOKEN`; the
//! coordinator compares it in constant time. Both sides spell it here.

use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;
use tonic::metadata::{Ascii, MetadataValue};

/// The metadata key the token travels in.
pub const AUTHORIZATION: &str = "authorization";

/// The metadata value for `token`.
pub fn bearer(token: &str) -> String {
    format!("Bearer {token}")
}

/// Adds the shared token to every call a client makes.
#[derive(Clone)]
pub struct TokenInterceptor(Option<MetadataValue<Ascii>>);

impl TokenInterceptor {
    pub fn new(token: Option<&str>) -> Result<TokenInterceptor, String> {
        token
            .map(|t| {
                bearer(t)
                    .parse()
                    .map_err(|_| "the token must be printable ASCII".to_string())
            })
            .transpose()
            .map(TokenInterceptor)
    }
}

impl tonic::service::Interceptor for TokenInterceptor {
    fn call(
        &mut self,
        mut request: tonic::Request<()>,
    ) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(v) = &self.0 {
            request.metadata_mut().insert(AUTHORIZATION, v.clone());
        }
        Ok(request)
    }
}

/// The server's side: whether a request carries the expected token. Both values are hashed
/// first and the digests compared in constant time, so neither the position of the first
/// difference nor the token's length shows in the time taken.
#[derive(Clone)]
pub struct TokenCheck {
    expected: Option<[u8; 32]>,
}

impl TokenCheck {
    /// `None`: every request passes.
    pub fn new(token: Option<&str>) -> TokenCheck {
        TokenCheck {
            expected: token.map(|t| digest(bearer(t).as_bytes())),
        }
    }

    pub fn is_required(&self) -> bool {
        self.expected.is_some()
    }

    /// Whether an `authorization` header's value may pass (`Bearer TOKEN`).
    pub fn allows_header(&self, value: &[u8]) -> bool {
        self.expected
            .is_none_or(|expected| digest(value).ct_eq(&expected).into())
    }

    /// Whether a bare token (a dashboard's cookie or login form) may pass.
    pub fn allows_token(&self, token: &str) -> bool {
        self.allows_header(bearer(token).as_bytes())
    }

    /// Whether `request` may pass.
    pub fn allows<T>(&self, request: &tonic::Request<T>) -> bool {
        let Some(expected) = &self.expected else {
            return true;
        };
        let given = request
            .metadata()
            .get(AUTHORIZATION)
            .map_or(&b""[..], |v| v.as_bytes());
        digest(given).ct_eq(expected).into()
    }
}

fn digest(bytes: &[u8]) -> [u8; 32] {
    Sha256::digest(bytes).into()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(value: Option<&str>) -> tonic::Request<()> {
        let mut r = tonic::Request::new(());
        if let Some(v) = value {
            r.metadata_mut().insert(AUTHORIZATION, v.parse().unwrap());
        }
        r
    }

    #[test]
    fn only_the_exact_token_passes() {
        let check = TokenCheck::new(Some("s3cret"));
        assert!(check.allows(&request(Some("Bearer s3cret"))));
        for wrong in [
            None,
            Some("Bearer s3cres"),
            Some("Bearer s3cret2"),
            Some("s3cret"),
        ] {
            assert!(!check.allows(&request(wrong)), "{wrong:?}");
        }
        assert!(TokenCheck::new(None).allows(&request(None)));
    }
}
