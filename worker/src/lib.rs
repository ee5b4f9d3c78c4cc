//! The networked worker: joins a coordinator, fetches the scene bundle by content hash (cached
//! by hash, the BVH built once per scene), leases batches, renders them on a rayon pool while
//! heartbeating from the async side, and submits their sums. Stateless: everything it holds can
//! be rebuilt from the coordinator. If the coordinator goes away it retries with capped,
//! jittered backoff and carries on when it returns.
//!
//! The estimator itself is `tessera-render`, which knows nothing of this crate or of gRPC.

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::time::{Duration, Instant};

pub mod events;

pub use events::{Event, Events, Severity};
use tessera_job::sums::encode_sums;
use tessera_job::{Bundle, ESTIMATOR_VERSION, PathStats, RenderSettings, WorkItem};
use tessera_proto::auth::TokenInterceptor;
use tessera_proto::coordinator_client::CoordinatorClient;
use tessera_proto::{
    BatchSums, FetchBundleRequest, HeartbeatRequest, JoinRequest, LeaseRequest, LeaveRequest,
    MAX_BATCHES_PER_SUBMIT, PROTOCOL_VERSION, SUBMIT_BYTES_TARGET, SubmitRequest,
};
use tessera_render::render::render_tile;
use tessera_render::{LightSamplers, Scene};
use tokio::sync::{mpsc, watch};
use tonic::Code;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};

/// How often a rendering worker tells the coordinator it is alive.
pub const HEARTBEAT: Duration = Duration::from_secs(1);
/// Submissions awaiting their acknowledgement at once, at most: the coordinator's limit of
/// concurrent requests a connection. The coordinator acknowledges a result once its journal
/// holds it durably, and groups those syncs (up to 0.1 s apart), so a fast worker needs many.
const MAX_SUBMITS_IN_FLIGHT: usize = 64;
/// Work kept in hand beyond what is rendering, at the measured throughput.
const AHEAD: Duration = Duration::from_millis(500);
/// How long a finished batch may wait for others to share its submission (one call for a few
/// batches spares the per-call costs on both sides). Nothing waits once nothing is rendering.
const SUBMIT_DELAY: Duration = Duration::from_millis(100);
const BACKOFF_MIN: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(5);
/// The largest message a worker accepts (the scene bundle comes in one).
const MAX_MESSAGE: usize = 1 << 30;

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
}

type Client = CoordinatorClient<InterceptedService<Channel, TokenInterceptor>>;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The coordinator said the job is complete.
    JobDone,
    /// Ctrl-C: the batches in hand were finished (first Ctrl-C) or abandoned (second).
    Interrupted,
}

#[derive(Debug, Clone)]
pub struct WorkerSummary {
    pub reason: StopReason,
    pub batches: u64,
    pub samples: u64,
    /// Seconds since the worker started.
    pub seconds: f64,
    /// Seconds the render threads spent rendering, summed over threads.
    pub render_seconds: f64,
}

impl WorkerSummary {
    /// The share of the render threads' time spent rendering (the rest waited for work, for
    /// the scene or for the coordinator).
    pub fn busy(&self, threads: usize) -> f64 {
        self.render_seconds / (self.seconds * threads.max(1) as f64).max(1e-9)
    }
}

/// What a worker rendered, over all its sessions.
#[derive(Debug, Clone, Copy, Default)]
struct Totals {
    batches: u64,
    samples: u64,
    render_seconds: f64,
}

impl Totals {
    fn summary(self, reason: StopReason, start: Instant) -> WorkerSummary {
        WorkerSummary {
            reason,
            batches: self.batches,
            samples: self.samples,
            seconds: start.elapsed().as_secs_f64(),
            render_seconds: self.render_seconds,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    #[error("the coordinator refused this worker: {0}")]
    Refused(String),
    #[error("{0}")]
    Fatal(String),
}

/// How a session with one coordinator ended.
enum SessionEnd {
    Done,
    Interrupted,
    /// The connection or the coordinator's memory of us was lost: join again.
    Lost(String),
}

struct BatchResult {
    work: WorkItem,
    sums: Result<(Vec<u8>, PathStats), String>,
    samples: u64,
    seconds: f64,
}

/// Capped exponential backoff with jitter.
struct Backoff {
    next: Duration,
    state: u64,
}

impl Backoff {
    fn new() -> Backoff {
        // Workers started together (a container fleet, where every pid is 1) must not back off
        // in lockstep: seed from the OS's entropy, which std's hasher keys are drawn from.
        use std::hash::{BuildHasher, Hasher};
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u32(std::process::id());
        Backoff {
            next: BACKOFF_MIN,
            state: h.finish() | 1,
        }
    }

    fn reset(&mut self) {
        self.next = BACKOFF_MIN;
    }

    /// The next wait: uniform in [d/2, d], d doubling up to the cap.
    fn wait(&mut self) -> Duration {
        self.state = tessera_render::sampler::mix64(self.state.wrapping_add(0x9e37_79b9_7f4a_7c15));
        let jitter = 0.5 + 0.5 * (self.state >> 11) as f64 / (1u64 << 53) as f64;
        let d = self.next.mul_f64(jitter);
        self.next = (self.next * 2).min(BACKOFF_MAX);
        d
    }
}

/// Samples per second of the whole worker: an average of its batches' single-thread rates
/// times the thread count.
struct Throughput {
    per_thread: f64,
    threads: usize,
}

impl Throughput {
    fn record(&mut self, samples: u64, seconds: f64) {
        if seconds <= 0.0 {
            return;
        }
        let rate = samples as f64 / seconds;
        self.per_thread = if self.per_thread == 0.0 {
            rate
        } else {
            0.8 * self.per_thread + 0.2 * rate
        };
    }

    fn rate(&self) -> f64 {
        self.per_thread * self.threads as f64
    }
}

async fn connect(url: &str, token: &TokenInterceptor, ca: Option<&[u8]>) -> Result<Client, String> {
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
                        format!("refused: {}", s.message())
                    } else {
                        format!("join failed: {}", s.message())
                    }
                })?
                .into_inner();
            let job = joined.job.ok_or("the coordinator sent no job")?;
            if job.estimator_version != ESTIMATOR_VERSION {
                return Err(format!(
                    "refused: the job's sums come from estimator version {}, this worker renders version {ESTIMATOR_VERSION}",
                    job.estimator_version
                ));
            }
            let settings =
                RenderSettings::try_from(job.settings.ok_or("the job carries no settings")?)
                    .map_err(|e| format!("the job's settings: {e}"))?;
            Ok::<_, String>((client, joined.worker_id, job, settings))
        };
        let (mut client, worker_id, job, settings) = match attempt.await {
            Ok(x) => x,
            Err(e) if e.starts_with("refused: ") => {
                return Err(WorkerError::Refused(e["refused: ".len()..].to_string()));
            }
            Err(e) => {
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
        if failures > 0 {
            events(Event::Reconnected {
                coordinator: config.coordinator.clone(),
            });
        }
        failures = 0;
        backoff.reset();
        let scene = match scenes.get(&job.bundle_hash) {
            Some(s) => s.clone(),
            None => match fetch_scene(&mut client, &worker_id, &job.bundle_hash).await {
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

/// Fetch the bundle, check its content hash, load the scene (BVH included) off the async
/// threads.
async fn fetch_scene(
    client: &mut Client,
    worker_id: &str,
    hash: &[u8],
) -> Result<Arc<Scene>, String> {
    let reply = client
        .fetch_bundle(FetchBundleRequest {
            worker_id: worker_id.to_string(),
            bundle_hash: hash.to_vec(),
        })
        .await
        .map_err(|s| format!("fetching the bundle: {}", s.message()))?
        .into_inner();
    let bundle = Bundle::from(reply);
    if bundle.content_hash().as_slice() != hash {
        return Err("the bundle received does not match its content hash".into());
    }
    let scene = tokio::task::spawn_blocking(move || Scene::load(&bundle))
        .await
        .map_err(|e| e.to_string())?
        .map_err(|e| e.to_string())?;
    Ok(Arc::new(scene))
}

struct Session {
    client: Client,
    worker_id: String,
    scene: Arc<Scene>,
    /// Built once per session (a light hierarchy is not free).
    lights: Arc<LightSamplers>,
    settings: RenderSettings,
    pool: Arc<rayon::ThreadPool>,
    threads: usize,
    events: Events,
}

impl Session {
    /// The work a leased batch asks for, if it fits the job's film and sample count.
    fn check_batch(&self, b: &tessera_proto::Batch) -> Result<WorkItem, String> {
        let impossible = || format!("the coordinator sent an impossible batch {b:?}");
        let work = WorkItem::try_from(b).map_err(|_| impossible())?;
        let t = work.tile;
        let fits =
            t.x.checked_add(t.width)
                .is_some_and(|r| r <= self.scene.width)
                && t.y
                    .checked_add(t.height)
                    .is_some_and(|r| r <= self.scene.height)
                && work.samples.end <= self.settings.spp;
        if fits { Ok(work) } else { Err(impossible()) }
    }

    fn spawn(&self, work: WorkItem, tx: &mpsc::UnboundedSender<BatchResult>) {
        let (scene, lights, settings, tx) = (
            self.scene.clone(),
            self.lights.clone(),
            self.settings,
            tx.clone(),
        );
        self.pool.spawn(move || {
            let start = Instant::now();
            let samples = work.sample_count();
            let sums = catch_unwind(AssertUnwindSafe(|| {
                let mut stats = PathStats::default();
                let sums = render_tile(
                    &scene,
                    &lights,
                    &settings,
                    &work.tile,
                    work.samples.clone(),
                    &mut stats,
                );
                (encode_sums(&sums), stats)
            }))
            .map_err(|p| {
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "panic".into())
            });
            let _ = tx.send(BatchResult {
                work,
                sums,
                samples,
                seconds: start.elapsed().as_secs_f64(),
            });
        });
    }

    async fn leave(&mut self, reason: &str) {
        let _ = self
            .client
            .leave(LeaveRequest {
                worker_id: self.worker_id.clone(),
                reason: reason.to_string(),
            })
            .await;
    }

    async fn run(
        mut self,
        interrupts: &mut watch::Receiver<u32>,
        totals: &mut Totals,
    ) -> SessionEnd {
        let (tx, mut rx) = mpsc::unbounded_channel::<BatchResult>();
        let mut in_flight: usize = 0;
        let mut in_flight_samples: u64 = 0;
        let mut throughput = Throughput {
            per_thread: 0.0,
            threads: self.threads,
        };
        let mut finishing = false;
        let mut next_lease = Instant::now();
        let mut submits: tokio::task::JoinSet<(String, Result<bool, tonic::Status>)> =
            tokio::task::JoinSet::new();
        // Finished batches not yet sent, and when the first of them finished.
        let mut pending: Vec<BatchSums> = Vec::new();
        let mut pending_since = Instant::now();
        let mut heartbeat = tokio::time::interval(HEARTBEAT);
        heartbeat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            // Keep about AHEAD of work in hand beyond what is rendering.
            let want_more = if throughput.rate() > 0.0 {
                (in_flight_samples as f64) < throughput.rate() * AHEAD.as_secs_f64()
            } else {
                in_flight < self.threads
            };
            if !finishing && want_more && Instant::now() >= next_lease {
                let request = LeaseRequest {
                    worker_id: self.worker_id.clone(),
                    samples_per_second: throughput.rate(),
                    batches_in_hand: in_flight as u32,
                };
                let reply = match self.client.lease(request).await {
                    Ok(r) => r.into_inner(),
                    Err(s) => return SessionEnd::Lost(s.message().to_string()),
                };
                if reply.job_done {
                    return SessionEnd::Done;
                }
                if reply.batches.is_empty() {
                    next_lease =
                        Instant::now() + Duration::from_millis(reply.retry_after_ms.max(10) as u64);
                }
                for b in &reply.batches {
                    let work = match self.check_batch(b) {
                        Ok(w) => w,
                        Err(e) => {
                            (self.events)(Event::BadBatch { message: e });
                            continue;
                        }
                    };
                    in_flight += 1;
                    in_flight_samples += work.sample_count();
                    self.spawn(work, &tx);
                }
            }
            let send_now = !pending.is_empty()
                && (in_flight == 0
                    || pending.len() >= MAX_BATCHES_PER_SUBMIT
                    || pending.iter().map(|b| b.sums.len()).sum::<usize>() >= SUBMIT_BYTES_TARGET
                    || pending_since.elapsed() >= SUBMIT_DELAY);
            if send_now && submits.len() < MAX_SUBMITS_IN_FLIGHT {
                let batches = std::mem::take(&mut pending);
                let what = describe(&batches);
                let request = SubmitRequest {
                    worker_id: self.worker_id.clone(),
                    batches,
                };
                // Submit without waiting: the coordinator acknowledges only once the batches
                // are durable, and rendering and leasing must not wait for its disk.
                let mut client = self.client.clone();
                submits.spawn(async move {
                    (
                        what,
                        client.submit(request).await.map(|r| r.get_ref().job_done),
                    )
                });
            }
            if finishing && in_flight == 0 && submits.is_empty() && pending.is_empty() {
                self.leave("interrupted; finished the batches in hand")
                    .await;
                return SessionEnd::Interrupted;
            }
            let wait_for_lease = tokio::time::sleep_until(next_lease.into());
            tokio::select! {
                Some(result) = rx.recv() => {
                    in_flight -= 1;
                    in_flight_samples -= result.samples;
                    // With fewer in hand the coordinator may have backups for us now: an empty
                    // reply's wait ends when a batch does.
                    next_lease = next_lease.min(Instant::now());
                    let (sums, stats) = match result.sums {
                        Ok(x) => x,
                        Err(panic) => {
                            (self.events)(Event::Panicked { tile: result.work.id.tile, pass: result.work.id.pass, message: panic });
                            self.leave("a render panicked").await;
                            return SessionEnd::Interrupted;
                        }
                    };
                    throughput.record(result.samples, result.seconds);
                    totals.batches += 1;
                    totals.samples += result.samples;
                    totals.render_seconds += result.seconds;
                    if pending.is_empty() {
                        pending_since = Instant::now();
                    }
                    pending.push(BatchSums {
                        tile: result.work.id.tile,
                        pass: result.work.id.pass,
                        sums,
                        stats: Some((&stats).into()),
                    });
                }
                Some(joined) = submits.join_next(), if !submits.is_empty() => {
                    match joined {
                        Ok((_, Ok(true))) => return SessionEnd::Done,
                        Ok((_, Ok(false))) => {}
                        Ok((what, Err(s))) if s.code() == Code::InvalidArgument => {
                            (self.events)(Event::SubmissionRejected { what, message: s.message().to_string() });
                        }
                        Ok((_, Err(s))) => return SessionEnd::Lost(s.message().to_string()),
                        Err(e) => return SessionEnd::Lost(format!("a submission task failed: {e}")),
                    }
                }
                _ = tokio::time::sleep_until((pending_since + SUBMIT_DELAY).into()), if !pending.is_empty() && submits.len() < MAX_SUBMITS_IN_FLIGHT => {}
                _ = heartbeat.tick() => {
                    match self.client.heartbeat(HeartbeatRequest { worker_id: self.worker_id.clone() }).await {
                        Ok(r) if r.get_ref().job_done => return SessionEnd::Done,
                        Ok(_) => {}
                        Err(s) => return SessionEnd::Lost(s.message().to_string()),
                    }
                }
                changed = interrupts.changed() => {
                    let count = if changed.is_ok() { *interrupts.borrow() } else { 2 };
                    if count >= 2 || in_flight == 0 {
                        (self.events)(Event::Interrupted { in_hand: in_flight, abandoning: true });
                        self.leave("interrupted; abandoned the batches in hand").await;
                        return SessionEnd::Interrupted;
                    }
                    (self.events)(Event::Interrupted { in_hand: in_flight, abandoning: false });
                    finishing = true;
                }
                _ = wait_for_lease, if !finishing && Instant::now() < next_lease => {}
            }
        }
    }
}

/// "tile 3 pass 1" or "4 batches (tile 3 pass 1, …)", for the log.
fn describe(batches: &[BatchSums]) -> String {
    match batches {
        [b] => format!("tile {} pass {}", b.tile, b.pass),
        [b, ..] => format!(
            "a submission of {} batches (tile {} pass {}, …)",
            batches.len(),
            b.tile,
            b.pass
        ),
        [] => "an empty submission".into(),
    }
}
