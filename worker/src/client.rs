//! The connection to a coordinator: plain HTTP/2 or TLS, the shared token on every call. A
//! failed connection is explained by its cause and the fix, and sorted into a set-up mistake
//! (the worker stops: trying again cannot help) or a passing failure (it tries again).

use std::time::Duration;

use tessera_proto::auth::TokenInterceptor;
use tessera_proto::coordinator_client::CoordinatorClient;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};

/// The largest message a worker accepts (the scene bundle comes in one).
const MAX_MESSAGE: usize = 1 << 30;

pub(crate) type Client = CoordinatorClient<InterceptedService<Channel, TokenInterceptor>>;

/// A `--coordinator` URL that cannot work with the TLS flags given (or at all): a set-up
/// mistake, found before any connection.
#[derive(Debug, thiserror::Error)]
pub enum UrlError {
    #[error(
        "--coordinator {url}: no scheme; write http://{url} (or https://{url} with --ca for a coordinator that speaks TLS)"
    )]
    NoScheme { url: String },
    #[error("--coordinator {url}: not a URL ({error})")]
    NotAUrl {
        url: String,
        error: tonic::codegen::http::uri::InvalidUri,
    },
    #[error("--coordinator {url}: no host name")]
    NoHost { url: String },
    /// `rest`: the URL after its scheme.
    #[error(
        "--ca is given but --coordinator {url} is plain http://: write https://{rest} to speak TLS"
    )]
    CaForPlain { url: String, rest: String },
    #[error(
        "--coordinator {url} speaks TLS but no --ca was given: pass --ca with the PEM certificate of the authority that signed the coordinator's certificate"
    )]
    NoCa { url: String },
    #[error(
        "--coordinator {url}: the scheme must be http:// (plain) or https:// (TLS), not {scheme}://"
    )]
    Scheme { url: String, scheme: String },
}

/// Why the worker does not trust the coordinator's certificate.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum Distrust {
    /// Signed by another authority than `--ca` (or its signature does not verify).
    #[error("it is not signed by the authority in --ca: pass the CA certificate that signed it")]
    UnknownIssuer,
    /// Its subjectAltNames do not list `name`, the host the worker connected to.
    #[error(
        "it is not issued for the name {name}: connect by a name (or address) its subjectAltName lists"
    )]
    NotValidForName { name: String },
    #[error("it has expired: renew it on the coordinator")]
    Expired,
    /// Another verification failure, in the TLS library's words.
    #[error("{detail}: check --ca and the coordinator's --tls-cert")]
    Other { detail: String },
}

/// Why the worker could not talk to the coordinator, with the fix: a set-up mistake (the
/// worker stops, see [`ConnectError::is_setup`]) or a passing failure (it tries again).
#[derive(Debug, thiserror::Error)]
pub enum ConnectError {
    #[error(transparent)]
    Url(#[from] UrlError),
    /// The URL passed [`check_url`] but tonic cannot make an endpoint of it.
    #[error("--coordinator {url}: {detail}")]
    Endpoint { url: String, detail: String },
    #[error("TLS set-up for {url}: {detail}")]
    TlsSetup { url: String, detail: String },
    #[error("the coordinator at {url} has a TLS certificate this worker does not trust: {why}")]
    Untrusted { url: String, why: Distrust },
    /// A plain-text connection to the coordinator's TLS port.
    #[error(
        "the coordinator at {host} speaks TLS: write https:// and pass --ca with the authority that signed its certificate"
    )]
    SpeaksTls { host: String },
    /// A TLS connection to a plain-text port.
    #[error(
        "the coordinator at {host} answered in plain text, not TLS: write http:// without --ca, or start the coordinator with --tls-cert and --tls-key"
    )]
    AnsweredPlain { host: String },
    #[error(
        "cannot resolve the host name {name} in --coordinator {url} (check the name; trying again in case it is not registered yet)"
    )]
    CannotResolve { name: String, url: String },
    #[error(
        "nothing listens at {host} (connection refused): is the coordinator running, on that address?"
    )]
    Refused { host: String },
    #[error(
        "no answer from {host} within the connect timeout: is the address right, or a firewall in the way?"
    )]
    TimedOut { host: String },
    /// A plain connection closed (or answered in something other than HTTP/2) at its start:
    /// likely a TLS port.
    #[error(
        "the coordinator at {host} closed the connection at its start ({detail}): if it speaks TLS, write https:// and pass --ca"
    )]
    ClosedAtStart { host: String, detail: String },
    /// Anything else, in the words of the error and its sources.
    #[error("cannot talk to the coordinator at {url}: {detail}")]
    Other { url: String, detail: String },
}

impl ConnectError {
    /// A mistake in the worker's set-up (URL, TLS): trying again cannot help. Otherwise the
    /// coordinator is not reachable now (not started, restarting, the network): try again.
    pub fn is_setup(&self) -> bool {
        use ConnectError as E;
        match self {
            E::Url(_) | E::Endpoint { .. } | E::TlsSetup { .. } | E::Untrusted { .. } => true,
            E::SpeaksTls { .. } | E::AnsweredPlain { .. } => true,
            E::CannotResolve { .. } | E::Refused { .. } | E::TimedOut { .. } => false,
            E::ClosedAtStart { .. } | E::Other { .. } => false,
        }
    }
}

/// Check `--coordinator` and `--ca` against each other before any connection.
pub(crate) fn check_url(url: &str, has_ca: bool) -> Result<(), UrlError> {
    let url_ = || url.to_string();
    let Some((scheme, rest)) = url.split_once("://") else {
        return Err(UrlError::NoScheme { url: url_() });
    };
    let uri: tonic::codegen::http::Uri = url
        .parse()
        .map_err(|error| UrlError::NotAUrl { url: url_(), error })?;
    if uri.host().is_none_or(str::is_empty) {
        return Err(UrlError::NoHost { url: url_() });
    }
    match (scheme.to_ascii_lowercase().as_str(), has_ca) {
        ("http", false) | ("https", true) => Ok(()),
        ("http", true) => Err(UrlError::CaForPlain {
            url: url_(),
            rest: rest.to_string(),
        }),
        ("https", false) => Err(UrlError::NoCa { url: url_() }),
        _ => Err(UrlError::Scheme {
            url: url_(),
            scheme: scheme.to_string(),
        }),
    }
}

pub(crate) async fn connect(
    url: &str,
    token: &TokenInterceptor,
    ca: Option<&[u8]>,
) -> Result<Client, ConnectError> {
    let channel = channel(url, ca).await?;
    Ok(CoordinatorClient::with_interceptor(channel, token.clone())
        .max_decoding_message_size(MAX_MESSAGE)
        .max_encoding_message_size(MAX_MESSAGE))
}

/// A connection to the coordinator at `url` (TLS with `ca`), its URL checked first; a failure
/// explained by its cause and the fix.
pub(crate) async fn channel(url: &str, ca: Option<&[u8]>) -> Result<Channel, ConnectError> {
    check_url(url, ca.is_some())?;
    let mut endpoint =
        Endpoint::from_shared(url.to_string()).map_err(|e| ConnectError::Endpoint {
            url: url.to_string(),
            detail: causes(&e),
        })?;
    if let Some(ca) = ca {
        let host = endpoint
            .uri()
            .host()
            .unwrap_or("localhost")
            .trim_matches(['[', ']'])
            .to_string();
        endpoint = endpoint
            .tls_config(
                ClientTlsConfig::new()
                    .ca_certificate(Certificate::from_pem(ca))
                    .domain_name(host),
            )
            .map_err(|e| ConnectError::TlsSetup {
                url: url.to_string(),
                detail: causes(&e),
            })?;
    }
    endpoint
        .connect_timeout(Duration::from_secs(3))
        .tcp_nodelay(true)
        // Windows that grow to the link's bandwidth-delay product (the bundle comes this way;
        // the default 64 KiB caps a slow link at 64 KiB a round trip).
        .http2_adaptive_window(true)
        .connect()
        .await
        .map_err(|e| explain(url, &causes(&e)))
}

/// A connection failure to `url` as its cause and its fix, from the error's text `causes`
/// (the chain hyper, rustls and the OS give).
pub(crate) fn explain(url: &str, causes: &str) -> ConnectError {
    explain_with(url, causes, "")
}

/// The host (and port) of `url`, and the host's name alone.
fn host_and_name(url: &str) -> (&str, &str) {
    let host = url
        .split_once("://")
        .map_or(url, |(_, rest)| rest)
        .split('/')
        .next()
        .unwrap_or(url);
    (host, host.rsplit_once(':').map_or(host, |(h, _)| h))
}

/// [`explain`], also looking in `hidden` (detail not worth showing: the debug form of an
/// HTTP/2 GOAWAY carries the coordinator's own words).
pub(crate) fn explain_with(url: &str, causes: &str, hidden: &str) -> ConnectError {
    let lower = format!("{causes} {hidden}").to_ascii_lowercase();
    let (host, name) = host_and_name(url);
    let (url, host, name) = (url.to_string(), host.to_string(), name.to_string());
    if lower.contains("invalid peer certificate") {
        let why = if [
            "unknownissuer",
            "unknown issuer",
            "badsignature",
            "bad signature",
        ]
        .iter()
        .any(|k| lower.contains(k))
        {
            Distrust::UnknownIssuer
        } else if lower.contains("notvalidforname") || lower.contains("not valid for name") {
            Distrust::NotValidForName { name }
        } else if lower.contains("expired") {
            Distrust::Expired
        } else {
            Distrust::Other {
                detail: causes.to_string(),
            }
        };
        return ConnectError::Untrusted { url, why };
    }
    if lower.contains("this coordinator speaks tls") {
        return ConnectError::SpeaksTls { host };
    }
    if lower.contains("corrupt message") || lower.contains("invalidcontenttype") {
        return ConnectError::AnsweredPlain { host };
    }
    if lower.contains("dns error") || lower.contains("failed to lookup address") {
        return ConnectError::CannotResolve { name, url };
    }
    if lower.contains("connection refused") {
        return ConnectError::Refused { host };
    }
    if lower.contains("timed out") || lower.contains("deadline") {
        return ConnectError::TimedOut { host };
    }
    if url.starts_with("http://")
        && (lower.contains("broken pipe")
            || lower.contains("frame with invalid size")
            || lower.contains("connection reset"))
    {
        return ConnectError::ClosedAtStart {
            host,
            detail: causes.to_string(),
        };
    }
    ConnectError::Other {
        url,
        detail: causes.to_string(),
    }
}

/// A status's message and its sources (a transport failure inside a call).
pub(crate) fn status_causes(s: &tonic::Status) -> String {
    let mut text = s.message().to_string();
    if let Some(source) = std::error::Error::source(s) {
        let inner = causes(source);
        if inner.starts_with(&text) {
            text = inner;
        } else if !text.contains(&inner) {
            text = format!("{text}: {inner}");
        }
    }
    text
}

/// An error and its sources, outermost first: `transport error: …: invalid peer certificate`.
pub(crate) fn causes(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut next = e.source();
    while let Some(s) = next {
        let part = s.to_string();
        if !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        next = s.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_are_checked_against_the_tls_flags() {
        assert!(check_url("http://127.0.0.1:7878", false).is_ok());
        assert!(check_url("https://farm.example:7878", true).is_ok());
        let no_scheme = check_url("127.0.0.1:7878", false).unwrap_err().to_string();
        assert!(
            no_scheme.contains("write http://127.0.0.1:7878"),
            "{no_scheme}"
        );
        let no_ca = check_url("https://h:1", false).unwrap_err().to_string();
        assert!(no_ca.contains("no --ca"), "{no_ca}");
        let plain_with_ca = check_url("http://h:1", true).unwrap_err().to_string();
        assert!(plain_with_ca.contains("https://h:1"), "{plain_with_ca}");
        assert!(
            check_url("ftp://h:1", false)
                .unwrap_err()
                .to_string()
                .contains("scheme")
        );
        assert!(matches!(
            check_url("http://:1", false),
            Err(UrlError::NoHost { url }) if url == "http://:1"
        ));
        assert!(matches!(
            check_url("https://h:1", false),
            Err(UrlError::NoCa { .. })
        ));
    }

    #[test]
    fn failures_are_explained_and_sorted() {
        let url = "https://farm:7878";
        let setup = |text: &str| {
            let e = explain(url, text);
            assert!(e.is_setup(), "{text}: passing: {e}");
            e.to_string()
        };
        let passing = |u: &str, text: &str| {
            let e = explain(u, text);
            assert!(!e.is_setup(), "{text}: set-up: {e}");
            e.to_string()
        };
        assert!(setup("transport error: invalid peer certificate: UnknownIssuer").contains("--ca"));
        assert!(
            setup("transport error: invalid peer certificate: NotValidForName")
                .contains("the name farm")
        );
        assert!(
            setup("transport error: received corrupt message of type InvalidContentType")
                .contains("plain text")
        );
        assert!(
            passing(
                url,
                "transport error: dns error: failed to lookup address information"
            )
            .contains("cannot resolve the host name farm")
        );
        assert!(
            passing(url, "tcp connect error: Connection refused (os error 111)")
                .contains("nothing listens at farm:7878")
        );
        assert!(
            passing(
                "http://farm:7878",
                "connection error: stream closed because of a broken pipe"
            )
            .contains("write https://")
        );
    }
}
