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

/// Why the worker could not talk to the coordinator.
#[derive(Debug, PartialEq)]
pub(crate) enum Failure {
    /// A mistake in the worker's set-up (URL, TLS): trying again cannot help.
    Setup(String),
    /// The coordinator is not reachable now (not started, restarting, the network): try again.
    Passing(String),
}

/// Check `--coordinator` and `--ca` against each other before any connection.
pub(crate) fn check_url(url: &str, has_ca: bool) -> Result<(), String> {
    let Some((scheme, rest)) = url.split_once("://") else {
        return Err(format!(
            "--coordinator {url}: no scheme; write http://{url} (or https://{url} with --ca for a coordinator that speaks TLS)"
        ));
    };
    let uri: tonic::codegen::http::Uri = url
        .parse()
        .map_err(|e| format!("--coordinator {url}: not a URL ({e})"))?;
    if uri.host().is_none_or(str::is_empty) {
        return Err(format!("--coordinator {url}: no host name"));
    }
    match (scheme.to_ascii_lowercase().as_str(), has_ca) {
        ("http", false) | ("https", true) => Ok(()),
        ("http", true) => Err(format!(
            "--ca is given but --coordinator {url} is plain http://: write https://{rest} to speak TLS"
        )),
        ("https", false) => Err(format!(
            "--coordinator {url} speaks TLS but no --ca was given: pass --ca with the PEM certificate of the authority that signed the coordinator's certificate"
        )),
        _ => Err(format!(
            "--coordinator {url}: the scheme must be http:// (plain) or https:// (TLS), not {scheme}://"
        )),
    }
}

pub(crate) async fn connect(
    url: &str,
    token: &TokenInterceptor,
    ca: Option<&[u8]>,
) -> Result<Client, Failure> {
    let channel = channel(url, ca).await?;
    Ok(CoordinatorClient::with_interceptor(channel, token.clone())
        .max_decoding_message_size(MAX_MESSAGE)
        .max_encoding_message_size(MAX_MESSAGE))
}

/// A connection to the coordinator at `url` (TLS with `ca`), its URL checked first; a failure
/// explained by its cause and the fix.
pub(crate) async fn channel(url: &str, ca: Option<&[u8]>) -> Result<Channel, Failure> {
    check_url(url, ca.is_some()).map_err(Failure::Setup)?;
    let mut endpoint = Endpoint::from_shared(url.to_string())
        .map_err(|e| Failure::Setup(format!("--coordinator {url}: {}", causes(&e))))?;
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
            .map_err(|e| Failure::Setup(format!("TLS set-up for {url}: {}", causes(&e))))?;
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
pub(crate) fn explain(url: &str, causes: &str) -> Failure {
    explain_with(url, causes, "")
}

/// [`explain`], also looking in `hidden` (detail not worth showing: the debug form of an
/// HTTP/2 GOAWAY carries the coordinator's own words).
pub(crate) fn explain_with(url: &str, causes: &str, hidden: &str) -> Failure {
    let lower = format!("{causes} {hidden}").to_ascii_lowercase();
    let host = url
        .split_once("://")
        .map_or(url, |(_, rest)| rest)
        .split('/')
        .next()
        .unwrap_or(url);
    let name = host.rsplit_once(':').map_or(host, |(h, _)| h);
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
            "it is not signed by the authority in --ca: pass the CA certificate that signed it"
                .to_string()
        } else if lower.contains("notvalidforname") || lower.contains("not valid for name") {
            format!(
                "it is not issued for the name {name}: connect by a name (or address) its subjectAltName lists"
            )
        } else if lower.contains("expired") {
            "it has expired: renew it on the coordinator".to_string()
        } else {
            format!("{causes}: check --ca and the coordinator's --tls-cert")
        };
        return Failure::Setup(format!(
            "the coordinator at {url} has a TLS certificate this worker does not trust: {why}"
        ));
    }
    if lower.contains("this coordinator speaks tls") {
        return Failure::Setup(format!(
            "the coordinator at {host} speaks TLS: write https:// and pass --ca with the authority that signed its certificate"
        ));
    }
    if lower.contains("corrupt message") || lower.contains("invalidcontenttype") {
        return Failure::Setup(format!(
            "the coordinator at {host} answered in plain text, not TLS: write http:// without --ca, or start the coordinator with --tls-cert and --tls-key"
        ));
    }
    if lower.contains("dns error") || lower.contains("failed to lookup address") {
        return Failure::Passing(format!(
            "cannot resolve the host name {name} in --coordinator {url} (check the name; trying again in case it is not registered yet)"
        ));
    }
    if lower.contains("connection refused") {
        return Failure::Passing(format!(
            "nothing listens at {host} (connection refused): is the coordinator running, on that address?"
        ));
    }
    if lower.contains("timed out") || lower.contains("deadline") {
        return Failure::Passing(format!(
            "no answer from {host} within the connect timeout: is the address right, or a firewall in the way?"
        ));
    }
    if url.starts_with("http://")
        && (lower.contains("broken pipe")
            || lower.contains("frame with invalid size")
            || lower.contains("connection reset"))
    {
        return Failure::Passing(format!(
            "the coordinator at {host} closed the connection at its start ({causes}): if it speaks TLS, write https:// and pass --ca"
        ));
    }
    Failure::Passing(format!("cannot talk to the coordinator at {url}: {causes}"))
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
        let no_scheme = check_url("127.0.0.1:7878", false).unwrap_err();
        assert!(
            no_scheme.contains("write http://127.0.0.1:7878"),
            "{no_scheme}"
        );
        let no_ca = check_url("https://h:1", false).unwrap_err();
        assert!(no_ca.contains("no --ca"), "{no_ca}");
        let plain_with_ca = check_url("http://h:1", true).unwrap_err();
        assert!(plain_with_ca.contains("https://h:1"), "{plain_with_ca}");
        assert!(
            check_url("ftp://h:1", false)
                .unwrap_err()
                .contains("scheme")
        );
        assert!(check_url("http://:1", false).is_err());
    }

    #[test]
    fn failures_are_explained_and_sorted() {
        let url = "https://farm:7878";
        let setup = |text: &str| match explain(url, text) {
            Failure::Setup(m) => m,
            Failure::Passing(m) => panic!("{text}: passing: {m}"),
        };
        let passing = |u: &str, text: &str| match explain(u, text) {
            Failure::Passing(m) => m,
            Failure::Setup(m) => panic!("{text}: set-up: {m}"),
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
