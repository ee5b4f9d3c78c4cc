//! The connection to a coordinator: plain HTTP/2 or TLS, the shared token on every call.

use std::time::Duration;

use tessera_proto::auth::TokenInterceptor;
use tessera_proto::coordinator_client::CoordinatorClient;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};

/// The largest message a worker accepts (the scene bundle comes in one).
const MAX_MESSAGE: usize = 1 << 30;

pub(crate) type Client = CoordinatorClient<InterceptedService<Channel, TokenInterceptor>>;

pub(crate) async fn connect(
    url: &str,
    token: &TokenInterceptor,
    ca: Option<&[u8]>,
) -> Result<Client, String> {
    let mut endpoint = Endpoint::from_shared(url.to_string())
        .map_err(|e| format!("bad coordinator URL {url:?}: {e}"))?;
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
            .map_err(|e| format!("TLS set-up for {url}: {e}"))?;
    }
    let channel = endpoint
        .connect_timeout(Duration::from_secs(3))
        .tcp_nodelay(true)
        .connect()
        .await
        .map_err(|e| format!("cannot reach the coordinator at {url}: {e}"))?;
    Ok(CoordinatorClient::with_interceptor(channel, token.clone())
        .max_decoding_message_size(MAX_MESSAGE)
        .max_encoding_message_size(MAX_MESSAGE))
}
