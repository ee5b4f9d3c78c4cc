//! tessera's coordinator: plans a job as tiles × sample batches, leases batches to workers over
//! gRPC, merges their sample sums and writes the EXR when the job is complete.
//!
//! [`Coordinator::start`] opens the job (resuming its journal); [`Coordinator::handle`] reads
//! its state while it runs; [`Coordinator::serve`] is the whole service until the job is done
//! or `shutdown` resolves. What happens is published as typed [`Event`]s. `main` only parses
//! arguments, sets up logging and passes Ctrl-C as `shutdown`.

mod bundles;
pub mod events;
pub mod job;
pub mod journal;
mod listener;
pub mod output;
mod service;

use std::collections::HashSet;
use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tessera_job::plan::MAX_BATCHES;
use tessera_job::{BatchId, Bundle, Film, JobSpec, PathStats, Plan, RenderSettings, exr};
use tessera_proto::auth::TokenCheck;
use tessera_proto::coordinator_server::CoordinatorServer;
use tokio::net::TcpListener;

pub use events::{Event, Events, Severity};
pub use job::{JobCounters, JobState, JobStatus, MAX_WORKERS, WorkerStatus};
use journal::{Journal, JournalWriter};
pub use journal::{JournalError, JournalHeader};

/// How long a finished job keeps answering so that workers learn it is done.
const DONE_GRACE: Duration = Duration::from_secs(3);

/// One job: what to render and where the image goes.
#[derive(Clone, Debug)]
pub struct JobConfig {
    /// The scene bundle (shared: the service serves it without a copy).
    pub bundle: Arc<Bundle>,
    /// The size of the chunks the bundle is served in ([`tessera_job::bundle::DEFAULT_CHUNK_BYTES`]).
    pub chunk_bytes: usize,
    pub width: u32,
    pub height: u32,
    pub settings: RenderSettings,
    pub tile_size: u32,
    pub batch_spp: u32,
    pub output: PathBuf,
    /// The journal's folder (`None`: no journal, nothing survives a crash).
    pub state_dir: Option<PathBuf>,
    /// Discard an existing journal and start over.
    pub fresh: bool,
    /// Write the current image (and compact the journal) this often; `None`: only at the end
    /// and on shutdown.
    pub checkpoint: Option<Duration>,
    /// The shared token every call must present (`authorization: Bearer …`); `None`: none.
    pub token: Option<String>,
    /// TLS certificate chain and private key (PEM); `None`: plain HTTP/2.
    pub tls: Option<(Vec<u8>, Vec<u8>)>,
    /// Replace an existing output that is not this job's image.
    pub overwrite: bool,
    /// Keep the journal once the job is complete (to add samples later); by default it is
    /// removed when the final EXR is written.
    pub keep_journal: bool,
    /// Also write a tone-mapped PNG preview here, whenever the EXR is written.
    pub preview: Option<PathBuf>,
}

impl JobConfig {
    /// The job's identity.
    pub fn spec(&self) -> JobSpec {
        JobSpec {
            bundle_hash: self.bundle.content_hash(),
            width: self.width,
            height: self.height,
            settings: self.settings,
            tile_size: self.tile_size,
            batch_spp: self.batch_spp,
        }
    }
}

/// A fresh random token (128 bits from the OS, hex).
pub fn generate_token() -> std::io::Result<String> {
    use std::io::Read;
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// The file in a state folder that keeps a generated token.
pub const TOKEN_FILE: &str = "token";

/// The token kept in `state_dir`'s [`TOKEN_FILE`], or a new one written there (readable by
/// its owner only), so a restarted coordinator accepts the workers it had. Returns the token
/// and whether it was generated now.
pub fn persistent_token(state_dir: &std::path::Path) -> std::io::Result<(String, bool)> {
    let path = state_dir.join(TOKEN_FILE);
    match std::fs::read_to_string(&path) {
        Ok(t) if !t.trim().is_empty() => return Ok((t.trim().to_string(), false)),
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    std::fs::create_dir_all(state_dir)?;
    let token = generate_token()?;
    exr::write_atomically(&path, |w| {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            w.get_ref()
                .set_permissions(std::fs::Permissions::from_mode(0o600))?;
        }
        std::io::Write::write_all(w, format!("{token}\n").as_bytes())
    })?;
    Ok((token, true))
}

/// The default state folder of an output: `OUT.exr.tessera/` beside it.
pub fn default_state_dir(output: &std::path::Path) -> PathBuf {
    output::beside(output, ".tessera")
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct JobSummary {
    pub job_id: String,
    /// False when the run was shut down before the job completed (no image written).
    pub complete: bool,
    /// From the start of the run to the last batch merged (or to the shutdown).
    pub seconds: f64,
    /// Batches found merged in the journal at start.
    pub resumed_batches: u64,
    /// Samples merged, of `total_samples`.
    pub samples_done: u64,
    pub total_samples: u64,
    pub counters: JobCounters,
    pub stats: PathStats,
    pub output: PathBuf,
    /// The output held this job's complete image already: nothing was rendered or written.
    pub already_complete: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum CoordinatorError {
    #[error("{0}")]
    Config(String),
    #[error("serving gRPC")]
    Transport(#[from] tonic::transport::Error),
    #[error(transparent)]
    Output(#[from] exr::ExrError),
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Journal(#[from] JournalError),
    #[error("stopping: {0}")]
    Persistence(String),
}

fn check(config: &JobConfig) -> Result<(), CoordinatorError> {
    if config.tile_size == 0 || config.tile_size > 1024 {
        return Err(CoordinatorError::Config(format!(
            "--tile {} must be in 1..=1024",
            config.tile_size
        )));
    }
    if config.batch_spp == 0 {
        return Err(CoordinatorError::Config(
            "--batch-spp must be at least 1".into(),
        ));
    }
    if config.settings.spp == 0 {
        return Err(CoordinatorError::Config("--spp must be at least 1".into()));
    }
    let plan = Plan::new(
        config.width,
        config.height,
        config.tile_size,
        config.settings.spp,
        config.batch_spp,
    );
    if plan.batch_count() > MAX_BATCHES {
        return Err(CoordinatorError::Config(format!(
            "the job has {} batches ({} tiles x {} passes), more than {MAX_BATCHES}: raise --tile or --batch-spp",
            plan.batch_count(),
            plan.tiles.len(),
            plan.passes
        )));
    }
    Ok(())
}

/// Open the journal and rebuild the job from it: the film, merged batches, and partly covered
/// ones (the old last pass of a job resumed with more samples).
fn resume(
    config: &JobConfig,
    spec: &JobSpec,
    plan: &mut Plan,
    events: &Events,
) -> Result<(Option<Journal>, Film, HashSet<BatchId>), CoordinatorError> {
    let mut film = Film::new(config.width, config.height, config.tile_size);
    let mut merged = HashSet::new();
    let Some(dir) = &config.state_dir else {
        return Ok((None, film, merged));
    };
    let (journal, recovered) =
        Journal::open(dir, JournalHeader::from(spec), film.clone(), config.fresh)?;
    if let Some(r) = recovered {
        if let Some(w) = &r.warning {
            events(Event::JournalRepaired {
                state_dir: dir.clone(),
                message: w.clone(),
            });
        }
        let most = r.covered.values().copied().max().unwrap_or(0);
        for (b, end) in &r.covered {
            if b.pass >= plan.passes || *end > plan.samples(b.pass).end {
                return Err(CoordinatorError::Config(format!(
                    "the journal in {} already holds samples up to {most} per pixel; rerun with --spp {most} or more, or --fresh to start over",
                    dir.display()
                )));
            }
            if *end == plan.samples(b.pass).end {
                merged.insert(*b);
            } else {
                plan.partial.insert(*b, *end);
            }
        }
        film = r.film;
        events(Event::Resumed {
            state_dir: dir.clone(),
            batches: merged.len(),
            records: r.records,
        });
    }
    Ok((Some(journal), film, merged))
}

/// Write the current image and compact the journal to one snapshot (both atomic).
///
/// The film is not copied under the lock: its clone shares every tile's sums, and a merge
/// during the writes copies only the tile it changes (see [`Film`]).
async fn checkpoint(
    state: &Mutex<JobState>,
    journal: Option<&JournalWriter>,
    config: &JobConfig,
    image_id: &str,
) -> Result<(), CoordinatorError> {
    let (film, compacted, samples) = {
        let s = state.lock().expect("state lock");
        let film = s.film().clone();
        // Queued under the lock: every append before it is in the snapshot, none after.
        let compacted = journal.map(|j| j.queue_compact(film.clone(), s.coverage()));
        (film, compacted, s.counters().samples_merged)
    };
    // An image with no sample in it says nothing: it is not written (and does not replace
    // whatever was there).
    if samples > 0 {
        let output = config.output.clone();
        let preview = config.preview.clone();
        let stamp = exr::Stamp {
            image_id: image_id.to_string(),
            samples,
        };
        tokio::task::spawn_blocking(move || {
            exr::write_film(&output, &film, &stamp)?;
            if let Some(png) = preview {
                tessera_job::preview::write_png(&png, &film)?;
            }
            Ok::<_, exr::ExrError>(())
        })
        .await
        .map_err(|e| std::io::Error::other(e.to_string()))??;
    }
    if let Some(wait) = compacted {
        wait.await
            .unwrap_or_else(|_| Err("the journal thread is gone".into()))
            .map_err(CoordinatorError::Persistence)?;
    }
    Ok(())
}

/// A read handle on a running coordinator's state.
#[derive(Clone)]
pub struct Handle {
    state: Arc<Mutex<JobState>>,
    job_id: String,
}

impl Handle {
    /// The job's id.
    pub fn job_id(&self) -> &str {
        &self.job_id
    }

    /// Where the job stands now, with every connected worker.
    pub fn status(&self) -> JobStatus {
        self.state
            .lock()
            .expect("state lock")
            .status(Instant::now())
    }
}

/// One job, opened and ready to serve.
pub struct Coordinator {
    config: JobConfig,
    spec: JobSpec,
    state: Arc<Mutex<JobState>>,
    journal: Option<JournalWriter>,
    resumed_batches: u64,
    events: Events,
    start: Instant,
    /// The output's lock, held until the job is served.
    lock: output::OutputLock,
    /// The output held this job's complete image already (its samples).
    already_complete: Option<u64>,
}

impl Coordinator {
    /// Check the job and open it: resume its journal if it has one (publishing what it found).
    pub fn start(config: JobConfig, events: Events) -> Result<Coordinator, CoordinatorError> {
        check(&config)?;
        let start = Instant::now();
        let spec = config.spec();
        let mut plan = Plan::new(
            config.width,
            config.height,
            config.tile_size,
            config.settings.spp,
            config.batch_spp,
        );
        // Before the journal is opened: two runs of one output must not share it.
        let lock = output::lock(&config.output).map_err(CoordinatorError::Config)?;
        let (journal, film, merged_before) = resume(&config, &spec, &mut plan, &events)?;
        let already_complete = replaces(&config, &spec, film.samples())?;
        let state = Arc::new(Mutex::new(JobState::new(plan, film, &merged_before)));
        Ok(Coordinator {
            journal: journal.map(JournalWriter::start),
            resumed_batches: merged_before.len() as u64,
            config,
            spec,
            state,
            events,
            start,
            lock,
            already_complete,
        })
    }

    pub fn handle(&self) -> Handle {
        Handle {
            state: self.state.clone(),
            job_id: self.spec.id(),
        }
    }

    /// Serve the job on `listener` until it is complete (the EXR written, workers told) or
    /// `shutdown` resolves (the current image written, the journal kept for a resume).
    pub async fn serve(
        self,
        listener: TcpListener,
        shutdown: impl Future<Output = ()>,
    ) -> Result<JobSummary, CoordinatorError> {
        let Coordinator {
            config,
            spec,
            state,
            journal,
            resumed_batches,
            events,
            start,
            lock,
            already_complete,
        } = self;
        if let Some(samples) = already_complete {
            // Opening found nothing to continue, so its journal holds only a header: it goes as
            // a finished job's does.
            retire_journal(journal, &config)?;
            drop(lock);
            let s = state.lock().expect("state lock");
            return Ok(JobSummary {
                job_id: spec.id(),
                complete: true,
                seconds: 0.0,
                resumed_batches,
                samples_done: samples,
                total_samples: s.total_samples(),
                counters: s.counters(),
                stats: s.stats(),
                output: config.output,
                already_complete: true,
            });
        }
        // The stamp of every image this run writes.
        let image_id = spec.image_id();
        let failure = Arc::new(Mutex::new(None::<String>));
        let merged = Arc::new(tokio::sync::Notify::new());
        let bundle_hash = spec.bundle_hash;
        let job = tessera_proto::Job {
            job_id: spec.id(),
            bundle_hash: bundle_hash.to_vec(),
            settings: Some((&config.settings).into()),
            tile_size: config.tile_size,
            batch_spp: config.batch_spp,
            estimator_version: tessera_job::ESTIMATOR_VERSION,
        };
        let max_message = (config.tile_size as usize).pow(2)
            * tessera_proto::MAX_SUM_BYTES_PER_PIXEL
            + tessera_proto::SUBMIT_BYTES_TARGET
            + (1 << 20);
        let service = service::CoordinatorService {
            state: state.clone(),
            bundle: Arc::new(bundles::BundleServer::new(
                config.bundle.clone(),
                config.chunk_bytes,
            )),
            bundle_hash,
            job,
            events: events.clone(),
            merged: merged.clone(),
            journal: journal.clone(),
            failure: failure.clone(),
        };
        let server = CoordinatorServer::new(service)
            .max_decoding_message_size(max_message)
            .max_encoding_message_size(config.chunk_bytes.max(1) + (1 << 20));
        let tokens = TokenCheck::new(config.token.as_deref());
        let auth_events = events.clone();
        let server = tonic::service::interceptor::InterceptedService::new(
            server,
            move |request: tonic::Request<()>| {
                if tokens.allows(&request) {
                    return Ok(request);
                }
                auth_events(Event::RequestRejected {
                    address: request
                        .remote_addr()
                        .map_or_else(|| "unknown address".to_string(), |a| a.to_string()),
                    reason: "missing or wrong token".into(),
                });
                Err(tonic::Status::unauthenticated(
                    "missing or wrong token (pass --token or set TESSERA_TOKEN)",
                ))
            },
        );
        let address = listener.local_addr()?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let mut builder = tonic::transport::Server::builder()
            .concurrency_limit_per_connection(64)
            .max_concurrent_streams(Some(128))
            // HTTP/2 flow-control windows sized by the measured bandwidth-delay product: the
            // default 64 KiB window caps a worker 500 ms away at 128 KiB/s of results (about
            // one tile's sums a second), while a fixed large window would let every
            // connection buffer that much.
            .http2_adaptive_window(Some(true))
            .timeout(Duration::from_secs(60));
        let router = builder.add_service(server);
        let until_stopped = async {
            let _ = stopped.await;
        };
        let serving = match &config.tls {
            Some((cert, key)) => {
                let acceptor =
                    listener::tls_acceptor(cert, key).map_err(CoordinatorError::Config)?;
                let incoming = listener::tls(listener, acceptor, events.clone());
                tokio::spawn(router.serve_with_incoming_shutdown(incoming, until_stopped))
            }
            None => {
                let incoming = listener::plain(listener, events.clone());
                tokio::spawn(router.serve_with_incoming_shutdown(incoming, until_stopped))
            }
        };
        events(Event::Listening {
            address,
            job_id: spec.id(),
        });

        // Wait for completion, expiring the leases of silent workers and checkpointing as time
        // passes.
        tokio::pin!(shutdown);
        let mut tick = tokio::time::interval(Duration::from_millis(250));
        let mut next_checkpoint = config.checkpoint.map(|d| Instant::now() + d);
        let outcome: Result<bool, CoordinatorError> = loop {
            if let Some(e) = failure.lock().expect("failure lock").clone() {
                break Err(CoordinatorError::Persistence(e));
            }
            if state.lock().expect("state lock").is_complete() {
                break Ok(true);
            }
            tokio::select! {
                _ = merged.notified() => {}
                _ = tick.tick() => {
                    let lost = {
                        let mut s = state.lock().expect("state lock");
                        s.expire(Instant::now());
                        s.take_events()
                    };
                    lost.into_iter().for_each(|e| events(e));
                    if let (Some(at), Some(every)) = (next_checkpoint, config.checkpoint)
                        && Instant::now() >= at
                    {
                        if let Err(e) = checkpoint(&state, journal.as_ref(), &config, &image_id).await {
                            break Err(e);
                        }
                        next_checkpoint = Some(Instant::now() + every);
                    }
                }
                _ = &mut shutdown => break Ok(false),
            }
        };
        let seconds = start.elapsed().as_secs_f64();
        let complete = match outcome {
            Ok(complete) => complete,
            Err(e) => {
                let _ = stop.send(());
                let _ = serving.await;
                return Err(e);
            }
        };
        // The final image, or on shutdown the current one; the journal compacted either way.
        let written = checkpoint(&state, journal.as_ref(), &config, &image_id).await;
        if written.is_ok() && complete {
            // Keep answering for a moment so connected workers learn that the job is done.
            let deadline = Instant::now() + DONE_GRACE;
            while Instant::now() < deadline && !state.lock().expect("state lock").all_told_done() {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
        let _ = stop.send(());
        serving
            .await
            .map_err(|e| std::io::Error::other(e.to_string()))??;
        written?;
        if complete {
            retire_journal(journal, &config)?;
        }
        drop(lock);
        let s = state.lock().expect("state lock");
        Ok(JobSummary {
            job_id: spec.id(),
            complete,
            seconds,
            resumed_batches,
            samples_done: s.counters().samples_merged,
            total_samples: s.total_samples(),
            counters: s.counters(),
            stats: s.stats(),
            output: config.output,
            already_complete: false,
        })
    }
}

/// The end of a finished job's journal: its writer stopped, and the journal removed unless
/// `--keep-journal` keeps it.
fn retire_journal(
    journal: Option<JournalWriter>,
    config: &JobConfig,
) -> Result<(), CoordinatorError> {
    drop(journal);
    if let (false, Some(dir)) = (config.keep_journal, &config.state_dir) {
        Journal::remove(dir)?;
    }
    Ok(())
}

/// Decide about an image already at the output, given the samples the journal brought back:
/// go on (`None`), or there is nothing to do (`Some(samples)`: this job's complete image), or
/// refuse (an image this run would replace without being asked to).
fn replaces(
    config: &JobConfig,
    spec: &JobSpec,
    resumed_samples: u64,
) -> Result<Option<u64>, CoordinatorError> {
    let shown = config.output.display();
    let total = config.width as u64 * config.height as u64 * config.settings.spp as u64;
    match output::existing(&config.output, &spec.image_id()) {
        output::Existing::Nothing => Ok(None),
        output::Existing::Other(why) if !config.overwrite => {
            Err(CoordinatorError::Config(format!(
                "{shown} exists and {why}: choose another -o, or pass --overwrite to replace it"
            )))
        }
        output::Existing::Other(_) => Ok(None),
        output::Existing::Ours { .. }
            if resumed_samples > 0 || config.fresh || config.overwrite =>
        {
            Ok(None)
        }
        output::Existing::Ours { samples } if samples >= total => Ok(Some(samples)),
        output::Existing::Ours { samples } => {
            let percent = 100.0 * samples as f64 / total.max(1) as f64;
            let why = if config.state_dir.is_some() {
                "its journal is gone (a job's journal is removed once it completes; --keep-journal keeps it to add samples later)"
            } else {
                "no journal continues it (--no-journal)"
            };
            Err(CoordinatorError::Config(format!(
                "{shown} holds this job's image at {percent:.1} % of the samples asked for, and {why}: pass --fresh to render it again from the start, or choose another -o"
            )))
        }
    }
}

/// [`Coordinator::start`] then [`Coordinator::serve`]: one job, served until it is done or
/// `shutdown` resolves.
pub async fn run(
    listener: TcpListener,
    config: JobConfig,
    events: Events,
    shutdown: impl Future<Output = ()>,
) -> Result<JobSummary, CoordinatorError> {
    Coordinator::start(config, events)?
        .serve(listener, shutdown)
        .await
}
