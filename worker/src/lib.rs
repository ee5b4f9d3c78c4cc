//! The networked worker: joins a coordinator, fetches the scene bundle by content hash (cached
//! by hash, the BVH built once per scene), leases batches, renders them on a rayon pool while
//! heartbeating from the async side, and submits their sums. Stateless: everything it holds can
//! be rebuilt from the coordinator. If the coordinator goes away it retries with capped,
//! jittered backoff and carries on when it returns.
//!
//! The estimator itself is `tessera-render`, which knows nothing of this crate or of gRPC.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

mod backoff;
pub mod cache;
mod client;
pub mod events;
mod session;
mod summary;

pub use events::{Event, Events, Severity};
pub use session::HEARTBEAT;
pub use summary::{StopReason, WorkerSummary};
use tessera_job::bundle::{Assembly, ChunkHash, Manifest};
use tessera_job::{Bundle, ESTIMATOR_VERSION, RenderSettings};
use tessera_proto::auth::TokenInterceptor;
use tessera_proto::{
    FetchChunksRequest, FetchManifestRequest, JoinRequest, LeaveRequest, PROTOCOL_VERSION,
};
use tessera_render::{LightSamplers, Scene};
use tokio::sync::watch;
use tonic::Code;

use crate::backoff::Backoff;
use crate::client::{Client, Failure, connect, explain_with};

/// Why a join failed.
enum JoinFailure {
    /// The coordinator refused this worker (token, version): it stops.
    Refused(String),
    /// A mistake in this worker's set-up: it stops.
    Setup(String),
    /// Passing: it tries again.
    Passing(String),
}

impl From<Failure> for JoinFailure {
    fn from(f: Failure) -> JoinFailure {
        match f {
            Failure::Setup(m) => JoinFailure::Setup(m),
            Failure::Passing(m) => JoinFailure::Passing(m),
        }
    }
}
use crate::session::{Session, SessionEnd};
use crate::summary::Totals;

pub struct WorkerConfig {
    /// The coordinator's URL, e.g. `http://127.0.0.1:7878`.
    pub coordinator: String,
    /// Render threads.
    pub threads: usize,
    /// A name for the coordinator's log.
    pub name: String,
    /// Where its events go.
    pub events: Events,
    /// A scene already loaded in this process, by its bundle's content hash (the embedded
    /// `tessera render` shares its scene instead of loading it twice).
    pub preloaded: Option<([u8; 32], Arc<Scene>)>,
    /// The shared token presented on every call (`authorization: Bearer …`).
    pub token: Option<String>,
    /// PEM certificate(s) of the authority that signed the coordinator's TLS certificate; with
    /// it the connection is TLS (the URL should be `https://`).
    pub ca: Option<Vec<u8>>,
    /// The disk cache of bundle chunks (`None`: every bundle is fetched whole, into memory).
    pub cache: Option<cache::ChunkCache>,
    /// Only fetch the job's bundle (into the cache), then leave: warms a host's cache before a
    /// big job.
    pub prefetch_only: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    #[error("the coordinator refused this worker: {0}")]
    Refused(String),
    #[error("{0}")]
    Fatal(String),
}

/// Run a worker until the job is done or it is interrupted. `interrupts` counts Ctrl-Cs.
pub async fn run(
    config: WorkerConfig,
    mut interrupts: watch::Receiver<u32>,
) -> Result<WorkerSummary, WorkerError> {
    let events = config.events.clone();
    let start = Instant::now();
    let pool = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(config.threads)
            .build()
            .map_err(|e| WorkerError::Fatal(format!("cannot start render threads: {e}")))?,
    );
    let token = TokenInterceptor::new(config.token.as_deref()).map_err(WorkerError::Fatal)?;
    let mut scenes: HashMap<Vec<u8>, Arc<Scene>> = HashMap::new();
    if let Some((hash, scene)) = &config.preloaded {
        scenes.insert(hash.to_vec(), scene.clone());
    }
    let mut backoff = Backoff::new();
    let mut totals = Totals::default();
    let mut failures = 0u32;
    let mut joined_before = false;
    loop {
        if *interrupts.borrow() > 0 {
            return Ok(totals.summary(StopReason::Interrupted, start));
        }
        let attempt = async {
            let mut client = connect(&config.coordinator, &token, config.ca.as_deref()).await?;
            let joined = client
                .join(JoinRequest {
                    protocol_version: PROTOCOL_VERSION,
                    worker_name: config.name.clone(),
                    threads: config.threads as u32,
                    estimator_version: ESTIMATOR_VERSION,
                })
                .await
                .map_err(|s| {
                    if matches!(s.code(), Code::FailedPrecondition | Code::Unauthenticated) {
                        JoinFailure::Refused(s.message().to_string())
                    } else if s.code() == Code::Unknown || s.code() == Code::Internal {
                        // A transport failure at the first call of a connection.
                        explain_with(
                            &config.coordinator,
                            &client::status_causes(&s),
                            &format!("{s:?}"),
                        )
                        .into()
                    } else {
                        JoinFailure::Passing(format!("join failed: {}", s.message()))
                    }
                })?
                .into_inner();
            let job = joined
                .job
                .ok_or(JoinFailure::Passing("the coordinator sent no job".into()))?;
            if job.estimator_version != ESTIMATOR_VERSION {
                return Err(JoinFailure::Refused(format!(
                    "the job's sums come from estimator version {}, this worker renders version {ESTIMATOR_VERSION}",
                    job.estimator_version
                )));
            }
            let settings = RenderSettings::try_from(
                job.settings
                    .ok_or(JoinFailure::Passing("the job carries no settings".into()))?,
            )
            .map_err(|e| JoinFailure::Passing(format!("the job's settings: {e}")))?;
            Ok::<_, JoinFailure>((client, joined.worker_id, job, settings))
        };
        let (mut client, worker_id, job, settings) = match attempt.await {
            Ok(x) => x,
            Err(JoinFailure::Refused(why)) => return Err(WorkerError::Refused(why)),
            Err(JoinFailure::Setup(why)) => return Err(WorkerError::Fatal(why)),
            Err(JoinFailure::Passing(e)) => {
                failures += 1;
                let wait = backoff.wait();
                if failures == 1 || failures.is_multiple_of(10) {
                    events(Event::Retrying {
                        error: e,
                        attempt: failures,
                        next_secs: wait.as_secs_f64(),
                    });
                }
                tokio::select! {
                    _ = tokio::time::sleep(wait) => {}
                    _ = interrupts.changed() => {}
                }
                continue;
            }
        };
        // The first connection is announced by `Joined`; a later one after failures is a
        // reconnection.
        if failures > 0 && joined_before {
            events(Event::Reconnected {
                coordinator: config.coordinator.clone(),
            });
        }
        failures = 0;
        joined_before = true;
        backoff.reset();
        if config.prefetch_only {
            match fetch_bundle(
                &mut client,
                &worker_id,
                &job.bundle_hash,
                config.cache.as_ref(),
            )
            .await
            {
                Ok((_, fetched)) => {
                    events(fetched);
                    let _ = client
                        .leave(LeaveRequest {
                            worker_id: worker_id.clone(),
                            reason: "prefetched the bundle".into(),
                        })
                        .await;
                    return Ok(totals.summary(StopReason::Prefetched, start));
                }
                Err(e) => {
                    events(Event::SceneFailed { error: e });
                    tokio::time::sleep(backoff.wait()).await;
                    continue;
                }
            }
        }
        let scene = match scenes.get(&job.bundle_hash) {
            Some(s) => s.clone(),
            None => match fetch_scene(
                &mut client,
                &worker_id,
                &job.bundle_hash,
                config.cache.as_ref(),
                &events,
            )
            .await
            {
                Ok(s) => {
                    events(Event::SceneLoaded {
                        name: s.name.clone(),
                        triangles: s.triangle_count(),
                        job_id: job.job_id.clone(),
                    });
                    scenes.insert(job.bundle_hash.clone(), s.clone());
                    s
                }
                Err(e) => {
                    events(Event::SceneFailed { error: e });
                    tokio::time::sleep(backoff.wait()).await;
                    continue;
                }
            },
        };
        events(Event::Joined {
            worker_id: worker_id.clone(),
            job_id: job.job_id.clone(),
            coordinator: config.coordinator.clone(),
        });
        let session = Session {
            client,
            worker_id,
            lights: Arc::new(LightSamplers::new(settings.light_sampler, &scene.emitters)),
            scene,
            settings,
            pool: pool.clone(),
            threads: config.threads,
            events: events.clone(),
        };
        match session.run(&mut interrupts, &mut totals).await {
            SessionEnd::Done => {
                return Ok(totals.summary(StopReason::JobDone, start));
            }
            SessionEnd::Interrupted => {
                return Ok(totals.summary(StopReason::Interrupted, start));
            }
            SessionEnd::Lost(e) => {
                events(Event::Lost { error: e });
                tokio::time::sleep(backoff.wait()).await;
            }
        }
    }
}

/// Fetch the bundle (see [`fetch_bundle`]), then load the scene (BVH included) off the async
/// threads.
async fn fetch_scene(
    client: &mut Client,
    worker_id: &str,
    hash: &[u8],
    cache: Option<&cache::ChunkCache>,
    events: &Events,
) -> Result<Arc<Scene>, String> {
    let (bundle, fetched) = fetch_bundle(client, worker_id, hash, cache).await?;
    events(fetched);
    let scene = tokio::task::spawn_blocking(move || Scene::load_owned(bundle))
        .await
        .map_err(|e| e.to_string())?
        .map_err(|e| e.to_string())?;
    Ok(Arc::new(scene))
}

/// Fetch the bundle with content hash `hash`: its manifest, then only the chunks the cache
/// lacks (streamed; each checked against its hash and stored), the rest read from the cache;
/// the whole checked against `hash`. Returns it and the [`Event::BundleFetched`] to publish.
async fn fetch_bundle(
    client: &mut Client,
    worker_id: &str,
    hash: &[u8],
    cache: Option<&cache::ChunkCache>,
) -> Result<(Bundle, Event), String> {
    let start = Instant::now();
    let manifest = client
        .fetch_manifest(FetchManifestRequest {
            worker_id: worker_id.to_string(),
            bundle_hash: hash.to_vec(),
        })
        .await
        .map_err(|s| format!("fetching the bundle's manifest: {}", s.message()))?
        .into_inner();
    let manifest =
        Manifest::try_from(manifest).map_err(|e| format!("the bundle's manifest: {e}"))?;
    let mut assembly = Assembly::new(&manifest).map_err(|e| e.to_string())?;
    let distinct: Vec<ChunkHash> = manifest.distinct_chunks().iter().map(|d| d.0).collect();
    if let Some(cache) = cache {
        for h in &distinct {
            if let Some(bytes) = cache.get(h) {
                assembly.place(h, &bytes).map_err(|e| e.to_string())?;
            }
        }
    }
    let missing: Vec<ChunkHash> = distinct
        .iter()
        .copied()
        .filter(|h| assembly.needs(h))
        .collect();
    let mut fetched_bytes = 0u64;
    if !missing.is_empty() {
        let mut stream = client
            .fetch_chunks(FetchChunksRequest {
                worker_id: worker_id.to_string(),
                bundle_hash: hash.to_vec(),
                chunks: missing.iter().map(|h| h.to_vec()).collect(),
            })
            .await
            .map_err(|s| format!("fetching the bundle's chunks: {}", s.message()))?
            .into_inner();
        while let Some(chunk) = stream
            .message()
            .await
            .map_err(|s| format!("fetching the bundle's chunks: {}", s.message()))?
        {
            let h = ChunkHash::try_from(chunk.hash.as_slice())
                .map_err(|_| "the coordinator sent a chunk hash of the wrong length")?;
            assembly.place(&h, &chunk.data).map_err(|e| e.to_string())?;
            fetched_bytes += chunk.data.len() as u64;
            if let Some(cache) = cache {
                cache.put(&h, &chunk.data)?;
            }
        }
    }
    let bundle = assembly.finish().map_err(|e| e.to_string())?;
    if bundle.content_hash().as_slice() != hash {
        return Err("the bundle received does not match its content hash".into());
    }
    if let Some(cache) = cache {
        cache.evict(&distinct.iter().copied().collect());
    }
    let fetched = Event::BundleFetched {
        bytes: manifest.size(),
        chunks: distinct.len(),
        fetched_chunks: missing.len(),
        fetched_bytes,
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok((bundle, fetched))
}
