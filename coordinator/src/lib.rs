//! tessera's coordinator: plans a job as tiles × sample batches, leases batches to workers over
//! gRPC, merges their sample sums and writes the EXR when the job is complete.
//!
//! [`Coordinator::start`] opens the job (resuming its journal); [`Coordinator::handle`] reads
//! its state while it runs; [`Coordinator::serve`] is the whole service until the job is done
//! or `shutdown` resolves. What happens is published as typed [`Event`]s. `main` only parses
//! arguments, sets up logging and passes Ctrl-C as `shutdown`.

mod bundles;
mod control;
mod dashboard;
pub mod events;
pub mod farm;
mod grpc;
pub mod job;
pub mod journal;
mod listener;
mod long_lived;
mod open;
pub mod output;
pub mod queue;
mod service;

use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tessera_job::{Bundle, JobSpec, PathStats, Plan, RenderSettings, exr};
use tokio::net::TcpListener;

pub use events::{Event, Events, Severity};
use farm::{Farm, FarmJob, JobRecord, LiveJob, Phase};
pub use job::{JobCounters, JobState, JobStatus, MAX_WORKERS, WorkerStatus};
use journal::{Journal, JournalWriter};
pub use journal::{JournalError, JournalHeader};
pub use long_lived::serve_queue;
pub use open::CoordinatorError;
use open::{check_plan, resume, wire_job};
pub use queue::ServiceConfig;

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

/// The plan's limits: tile side, batch size, samples, and batches in all.
fn check(config: &JobConfig) -> Result<(), CoordinatorError> {
    check_plan(
        config.width,
        config.height,
        &config.settings,
        config.tile_size,
        config.batch_spp,
    )
}

/// Write the current image and compact the journal to one snapshot (both atomic).
///
/// The film is not copied under the lock: its clone shares every tile's sums, and a merge
/// during the writes copies only the tile it changes (see [`tessera_job::Film`]).
async fn checkpoint(
    farm: &Mutex<Farm>,
    config: &JobConfig,
    image_id: &str,
) -> Result<(), CoordinatorError> {
    let (film, compacted, samples) = {
        let f = farm.lock().expect("farm lock");
        let live = f.jobs()[0]
            .live
            .as_ref()
            .expect("a one-job farm keeps its job live");
        let film = live.state.film().clone();
        // Queued under the lock: every append before it is in the snapshot, none after.
        let compacted = live
            .journal
            .as_ref()
            .map(|j| j.queue_compact(film.clone(), live.state.coverage()));
        (film, compacted, live.state.counters().samples_merged)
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
    farm: Arc<Mutex<Farm>>,
    job_id: String,
}

impl Handle {
    /// The job's id.
    pub fn job_id(&self) -> &str {
        &self.job_id
    }

    /// Where the job stands now, with every connected worker.
    pub fn status(&self) -> JobStatus {
        let f = self.farm.lock().expect("farm lock");
        let now = Instant::now();
        let live = f.jobs()[0]
            .live
            .as_ref()
            .expect("a one-job farm keeps its job live");
        JobStatus {
            workers: f.workers(now),
            ..live.state.status(now)
        }
    }
}

/// One job, opened and ready to serve.
pub struct Coordinator {
    config: JobConfig,
    spec: JobSpec,
    farm: Arc<Mutex<Farm>>,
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
        let (journal, film, merged_before) = resume(
            config.state_dir.as_deref(),
            config.fresh,
            &spec,
            &mut plan,
            &events,
        )?;
        let already_complete = replaces(&config, &spec, film.samples())?;
        let state = JobState::new(plan, film, &merged_before);
        let wire = wire_job(&spec, spec.id());
        let bundle = Arc::new(bundles::BundleServer::new(
            config.bundle.clone(),
            config.chunk_bytes,
        ));
        let record = JobRecord {
            id: spec.id(),
            name: config.bundle.name.clone(),
            priority: 0,
            phase: Phase::Active,
            seq: 1,
            submitted_unix: 0,
            width: config.width,
            height: config.height,
            spp: config.settings.spp,
            samples_done: 0,
            samples_total: state.total_samples(),
        };
        let mut farm = Farm::new(true);
        farm.add(FarmJob {
            record,
            live: Some(LiveJob::new(
                spec.clone(),
                state,
                wire,
                bundle,
                journal.map(JournalWriter::start),
            )),
        });
        Ok(Coordinator {
            resumed_batches: merged_before.len() as u64,
            config,
            spec,
            farm: Arc::new(Mutex::new(farm)),
            events,
            start,
            lock,
            already_complete,
        })
    }

    pub fn handle(&self) -> Handle {
        Handle {
            farm: self.farm.clone(),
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
            farm,
            resumed_batches,
            events,
            start,
            lock,
            already_complete,
        } = self;
        let summary = |farm: &Mutex<Farm>, complete, seconds, samples: Option<u64>| {
            let f = farm.lock().expect("farm lock");
            let s = &f.jobs()[0].live.as_ref().expect("live").state;
            JobSummary {
                job_id: spec.id(),
                complete,
                seconds,
                resumed_batches,
                samples_done: samples.unwrap_or(s.counters().samples_merged),
                total_samples: s.total_samples(),
                counters: s.counters(),
                stats: s.stats(),
                output: config.output.clone(),
                already_complete: samples.is_some(),
            }
        };
        if let Some(samples) = already_complete {
            // Opening found nothing to continue, so its journal holds only a header: it goes as
            // a finished job's does.
            retire_journal(&farm, &config)?;
            drop(lock);
            return Ok(summary(&farm, true, 0.0, Some(samples)));
        }
        // The stamp of every image this run writes.
        let image_id = spec.image_id();
        let failure = Arc::new(Mutex::new(None::<String>));
        let merged = Arc::new(tokio::sync::Notify::new());
        let address = listener.local_addr()?;
        let serving = grpc::serve(
            listener,
            grpc::Services {
                farm: farm.clone(),
                queue: None,
                events: events.clone(),
                merged: merged.clone(),
                failure: failure.clone(),
            },
            &grpc::Limits {
                max_tile: config.tile_size,
                chunk_bytes: config.chunk_bytes,
            },
            config.token.as_deref(),
            config.tls.as_ref(),
        )?;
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
            if farm.lock().expect("farm lock").done() {
                break Ok(true);
            }
            tokio::select! {
                _ = merged.notified() => {}
                _ = tick.tick() => {
                    let lost = {
                        let mut f = farm.lock().expect("farm lock");
                        f.tick(Instant::now());
                        f.take_events()
                    };
                    lost.into_iter().for_each(|e| events(e));
                    if let (Some(at), Some(every)) = (next_checkpoint, config.checkpoint)
                        && Instant::now() >= at
                    {
                        if let Err(e) = checkpoint(&farm, &config, &image_id).await {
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
                serving.stop().await?;
                return Err(e);
            }
        };
        // The final image, or on shutdown the current one; the journal compacted either way.
        let written = checkpoint(&farm, &config, &image_id).await;
        if written.is_ok() && complete {
            // Keep answering for a moment so connected workers learn that the job is done.
            let deadline = Instant::now() + DONE_GRACE;
            while Instant::now() < deadline && !farm.lock().expect("farm lock").all_told_done() {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
        serving.stop().await?;
        written?;
        if complete {
            retire_journal(&farm, &config)?;
        }
        drop(lock);
        Ok(summary(&farm, complete, seconds, None))
    }
}

/// The end of a finished job's journal: its writer stopped, and the journal removed unless
/// `--keep-journal` keeps it.
fn retire_journal(farm: &Mutex<Farm>, config: &JobConfig) -> Result<(), CoordinatorError> {
    let journal = farm.lock().expect("farm lock").jobs_mut()[0]
        .live
        .as_mut()
        .and_then(|l| l.journal.take());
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
