//! tessera's coordinator: plans a job as tiles × sample batches, leases batches to workers over
//! gRPC, merges their sample sums and writes the EXR when the job is complete.
//!
//! `run(listener, config, reporter, shutdown)` is the whole service; `main` only parses
//! arguments and passes Ctrl-C as `shutdown`.

pub mod job;
pub mod plan;
mod service;

use std::collections::HashSet;
use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use sha2::{Digest, Sha256};
use tessera_proto::coordinator_server::CoordinatorServer;
use tessera_worker::integrator::PathStats;
use tessera_worker::{Bundle, Film, LightSamplerKind, RenderSettings, SamplerKind, exr_io};
use tokio::net::TcpListener;
use tonic::transport::server::TcpIncoming;

pub use job::{JobCounters, JobState};
pub use plan::{BatchId, Plan};

/// Default tile side and batch size (samples per pixel per batch).
pub const DEFAULT_TILE: u32 = 32;
pub const DEFAULT_BATCH_SPP: u32 = 16;
/// The most batches a job may have (one bit each while it runs).
pub const MAX_BATCHES: usize = 1 << 30;
/// How long a finished job keeps answering so that workers learn it is done.
const DONE_GRACE: Duration = Duration::from_secs(3);

/// Where a coordinator's log lines and progress go (the CLI draws a progress bar).
pub trait Reporter: Send + Sync {
    fn log(&self, line: &str);
    /// Samples merged so far, of `total`, with `workers` connected.
    fn progress(&self, samples_done: u64, total: u64, workers: usize);
}

/// A reporter that prints log lines to stderr and ignores progress.
pub struct StderrReporter;

impl Reporter for StderrReporter {
    fn log(&self, line: &str) {
        eprintln!("{line}");
    }
    fn progress(&self, _: u64, _: u64, _: usize) {}
}

/// One job: what to render and where the image goes.
#[derive(Clone, Debug)]
pub struct JobConfig {
    pub bundle: Bundle,
    pub width: u32,
    pub height: u32,
    pub settings: RenderSettings,
    pub tile_size: u32,
    pub batch_spp: u32,
    pub output: PathBuf,
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct JobSummary {
    /// False when the run was shut down before the job completed (no image written).
    pub complete: bool,
    /// From the start of the run to the last batch merged (or to the shutdown).
    pub seconds: f64,
    pub counters: JobCounters,
    pub stats: PathStats,
    pub output: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum CoordinatorError {
    #[error("{0}")]
    Config(String),
    #[error("serving gRPC: {0}")]
    Transport(#[from] tonic::transport::Error),
    #[error("writing the image: {0}")]
    Output(#[from] exr_io::ExrError),
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// The job's identity: a hash of the bundle and of every setting that changes pixels (the
/// sample count excepted: more samples extend the same job).
pub fn job_id(bundle_hash: &[u8; 32], settings: &RenderSettings) -> String {
    let mut h = Sha256::new();
    h.update(b"tessera-job-v1");
    h.update(bundle_hash);
    h.update(settings.seed.to_le_bytes());
    h.update(settings.light_sampler.name().as_bytes());
    h.update([0]);
    h.update(settings.sampler.name().as_bytes());
    h.update(settings.max_depth.unwrap_or(0).to_le_bytes());
    h.finalize()
        .iter()
        .take(12)
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Settings as the wire spells them.
pub fn settings_to_wire(s: &RenderSettings) -> tessera_proto::RenderSettings {
    use tessera_proto::{LightSampler, Sampler};
    tessera_proto::RenderSettings {
        spp: s.spp,
        seed: s.seed,
        light_sampler: match s.light_sampler {
            LightSamplerKind::Uniform => LightSampler::Uniform,
            LightSamplerKind::Power => LightSampler::Power,
            LightSamplerKind::Spatial => LightSampler::Spatial,
        } as i32,
        sampler: match s.sampler {
            SamplerKind::Independent => Sampler::Independent,
            SamplerKind::Sobol => Sampler::Sobol,
        } as i32,
        max_depth: s.max_depth.unwrap_or(0),
    }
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

/// Serve one job on `listener` until it is complete (the EXR written, workers told) or
/// `shutdown` resolves.
pub async fn run(
    listener: TcpListener,
    config: JobConfig,
    reporter: Arc<dyn Reporter>,
    shutdown: impl Future<Output = ()>,
) -> Result<JobSummary, CoordinatorError> {
    check(&config)?;
    let start = Instant::now();
    let bundle_hash = config.bundle.content_hash();
    let plan = Plan::new(
        config.width,
        config.height,
        config.tile_size,
        config.settings.spp,
        config.batch_spp,
    );
    let state = Arc::new(Mutex::new(JobState::new(
        plan,
        Film::new(config.width, config.height),
        &HashSet::new(),
    )));
    let merged = Arc::new(tokio::sync::Notify::new());
    let job = tessera_proto::Job {
        job_id: job_id(&bundle_hash, &config.settings),
        bundle_hash: bundle_hash.to_vec(),
        settings: Some(settings_to_wire(&config.settings)),
        tile_size: config.tile_size,
        batch_spp: config.batch_spp,
    };
    let max_message =
        (config.tile_size as usize).pow(2) * tessera_proto::SUM_BYTES_PER_PIXEL + (1 << 20);
    let service = service::CoordinatorService {
        state: state.clone(),
        bundle: Arc::new(config.bundle.clone()),
        bundle_hash,
        job,
        reporter: reporter.clone(),
        merged: merged.clone(),
    };
    let server = CoordinatorServer::new(service)
        .max_decoding_message_size(max_message)
        .max_encoding_message_size(config.bundle.size() + (1 << 20));
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let incoming = TcpIncoming::from(listener).with_nodelay(Some(true));
    let serving = tokio::spawn(
        tonic::transport::Server::builder()
            .add_service(server)
            .serve_with_incoming_shutdown(incoming, async {
                let _ = stopped.await;
            }),
    );

    // Wait for completion, expiring the leases of silent workers as time passes.
    tokio::pin!(shutdown);
    let mut tick = tokio::time::interval(Duration::from_millis(250));
    let complete = loop {
        if state.lock().expect("state lock").is_complete() {
            break true;
        }
        tokio::select! {
            _ = merged.notified() => {}
            _ = tick.tick() => {
                let mut s = state.lock().expect("state lock");
                s.expire(Instant::now());
                for e in s.take_events() {
                    reporter.log(&e);
                }
            }
            _ = &mut shutdown => break false,
        }
    };

    let seconds = start.elapsed().as_secs_f64();
    if complete {
        let film = state.lock().expect("state lock").film().clone();
        let output = config.output.clone();
        tokio::task::spawn_blocking(move || exr_io::write_film(&output, &film))
            .await
            .map_err(|e| std::io::Error::other(e.to_string()))??;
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
    let s = state.lock().expect("state lock");
    Ok(JobSummary {
        complete,
        seconds,
        counters: s.counters(),
        stats: s.stats(),
        output: config.output,
    })
}
