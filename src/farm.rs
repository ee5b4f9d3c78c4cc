//! The farm's commands: `tessera coordinator`, `tessera worker`, and the embedded farm behind
//! `tessera render` (a coordinator and one worker in one process, over loopback gRPC: the same
//! code path as a farm, so the same bytes).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::Args;
use tessera_coordinator::{JobConfig, JobSummary, ServiceConfig};
use tessera_job::{Bundle, RenderSettings};
use tessera_job::{DEFAULT_BATCH_SPP, DEFAULT_TILE};
use tessera_render::Scene;
use tessera_worker::{StopReason, WorkerConfig};
use tokio::sync::watch;

use crate::args::SettingsArgs;
use crate::console::{Console, Mode, worker_events};
use crate::frames::FrameArgs;
use crate::log::emit;

/// Farm job settings beyond the render settings.
#[derive(Args, Clone, Debug)]
pub struct PlanArgs {
    /// Tile side in pixels.
    #[arg(long, default_value_t = DEFAULT_TILE, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub tile: u32,
    /// Samples per pixel in one batch.
    #[arg(long, default_value_t = DEFAULT_BATCH_SPP, value_parser = clap::value_parser!(u32).range(1..))]
    pub batch_spp: u32,
}

/// Crash safety: where the journal lives, starting over, checkpoints.
#[derive(Args, Clone, Debug)]
pub struct StateArgs {
    /// The journal's folder. Default: `OUT.exr.tessera/` beside the output.
    #[arg(long)]
    pub state: Option<PathBuf>,
    /// Discard the journal of an earlier run of this output and start over.
    #[arg(long)]
    pub fresh: bool,
    /// Write the current image (with its sample-count channel) this often, in seconds; 0: only at
    /// the end and on Ctrl-C/SIGTERM.
    #[arg(long, default_value_t = 60)]
    pub checkpoint_secs: u64,
    /// Keep no journal: nothing survives a crash (for measuring the journal's cost).
    #[arg(long, conflicts_with_all = ["state", "fresh", "keep_journal"])]
    pub no_journal: bool,
    /// Keep the journal once the job is complete, so that a later run with more --spp adds
    /// samples to this image instead of starting over. By default it is removed when the final
    /// EXR is written.
    #[arg(long)]
    pub keep_journal: bool,
    /// Replace an existing output that is not this job's image (another scene's or settings',
    /// or a file tessera did not write). Without it such a file is never touched.
    #[arg(long)]
    pub overwrite: bool,
}

/// The EXR to write, and the PNG preview beside it when the output is named `.png`. Any other
/// extension is refused before anything renders.
pub fn output_paths(
    output: Option<PathBuf>,
    scene_name: &str,
) -> Result<(PathBuf, Option<PathBuf>)> {
    let output = output.unwrap_or_else(|| PathBuf::from(format!("{scene_name}.exr")));
    let extension = output
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match extension.as_deref() {
        Some("exr") => Ok((output, None)),
        Some("png") => Ok((output.with_extension("exr"), Some(output))),
        _ => anyhow::bail!(
            "-o {}: tessera writes OpenEXR: name the output NAME.exr, or NAME.png for a tone-mapped PNG preview beside NAME.exr",
            output.display()
        ),
    }
}

impl StateArgs {
    /// The journal's folder for `output` (`None` with `--no-journal`).
    fn state_dir(&self, output: &std::path::Path) -> Option<PathBuf> {
        (!self.no_journal).then(|| {
            self.state
                .clone()
                .unwrap_or_else(|| tessera_coordinator::default_state_dir(output))
        })
    }

    /// Checkpoints this often (`None`: only at the end and on shutdown).
    fn checkpoint(&self) -> Option<std::time::Duration> {
        (self.checkpoint_secs > 0).then(|| std::time::Duration::from_secs(self.checkpoint_secs))
    }
}

/// The one job of a one-job run (`tessera render`, `tessera coordinator SCENE`): the one place
/// its configuration is built from the command line.
fn one_job(
    bundle: Bundle,
    (width, height): (u32, u32),
    settings: RenderSettings,
    plan: &PlanArgs,
    state: &StateArgs,
    (output, preview): (PathBuf, Option<PathBuf>),
) -> JobConfig {
    JobConfig {
        bundle: Arc::new(bundle),
        width,
        height,
        settings,
        tile_size: plan.tile,
        batch_spp: plan.batch_spp,
        state_dir: state.state_dir(&output),
        output,
        fresh: state.fresh,
        overwrite: state.overwrite,
        keep_journal: state.keep_journal,
        preview,
        frame: None,
    }
}

/// Resolves at the first Ctrl-C or SIGTERM.
async fn interrupted() {
    let mut count = interrupts();
    let _ = count.wait_for(|n| *n > 0).await;
}

#[derive(Args)]
pub struct CoordinatorArgs {
    /// Scene file (TOML, or Mitsuba 3 XML): serve this one job, write its EXR and exit. Absent with --state or
    /// --http: a long-lived service with a queue of jobs kept in --state (tessera submit adds
    /// jobs); absent otherwise: the embedded Cornell box as one job.
    scene: Option<PathBuf>,
    #[command(flatten)]
    defines: crate::args::DefineArgs,
    /// The dashboard's address (a long-lived service): jobs, workers, live previews, /metrics
    /// and /healthz over HTTP (HTTPS with --tls-cert).
    #[arg(long)]
    http: Option<SocketAddr>,
    /// Address to listen on.
    #[arg(long, default_value = "0.0.0.0:7878")]
    listen: SocketAddr,
    /// Output EXR. Default: `<scene-stem>.exr` in the current folder.
    #[arg(short, long)]
    output: Option<PathBuf>,
    #[command(flatten)]
    settings: SettingsArgs,
    #[command(flatten)]
    plan: PlanArgs,
    #[command(flatten)]
    state: StateArgs,
    /// The shared token workers must present. Listening on a non-loopback address without
    /// one, the coordinator generates one and prints it.
    #[arg(long, env = "TESSERA_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// TLS certificate chain (PEM); with --tls-key, the coordinator speaks TLS.
    #[arg(long, requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// TLS private key (PEM).
    #[arg(long, requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// Size of the chunks the scene bundle is served in (bytes). Workers cache chunks by hash,
    /// so a bundle that changes in one file is fetched again only in that file's chunks.
    #[arg(long, default_value_t = tessera_job::bundle::DEFAULT_CHUNK_BYTES as u32,
          value_parser = clap::value_parser!(u32).range(1..=(64 << 20)))]
    chunk_bytes: u32,
    /// Retention (a long-lived service): jobs done or cancelled this long ago are purged — their
    /// records, submissions and images — checked once a minute, e.g. 30d, 12h, 90m, 600s.
    /// Absent: kept until `tessera purge`.
    #[arg(long, value_parser = crate::args::parse_age)]
    keep_finished: Option<std::time::Duration>,
    /// The frame of an animated scene to serve (one job: one frame).
    #[arg(long, requires = "scene")]
    frame: Option<u32>,
}

#[derive(Args)]
pub struct WorkerArgs {
    /// The coordinator's URL.
    #[arg(
        long,
        env = "TESSERA_COORDINATOR",
        default_value = "http://127.0.0.1:7878"
    )]
    coordinator: String,
    /// Render threads. Default: all cores.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    threads: Option<u32>,
    /// A name for the coordinator's log. Default: host name, process id and a random suffix
    /// (containers all run as pid 1); the coordinator adds `-2`, `-3`, … to a name a connected
    /// worker has already.
    #[arg(long)]
    name: Option<String>,
    /// The coordinator's shared token.
    #[arg(long, env = "TESSERA_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// PEM certificate of the authority that signed the coordinator's TLS certificate (use an
    /// https:// URL).
    #[arg(long)]
    ca: Option<PathBuf>,
    /// Folder of the disk cache of scene-bundle chunks, kept across jobs and restarts (worker
    /// processes of one host may share it). Default: `$TESSERA_CACHE`, else
    /// `$XDG_CACHE_HOME/tessera`, else `~/.cache/tessera`.
    #[arg(long, conflicts_with = "no_cache")]
    cache: Option<PathBuf>,
    /// The most megabytes the cache keeps (the chunks used longest ago go first; those of the
    /// scene in use are kept even past it).
    #[arg(long, default_value_t = 10_240)]
    cache_max_mb: u64,
    /// Keep no cache: fetch every scene whole, into memory.
    #[arg(long)]
    no_cache: bool,
    /// Fetch the job's scene bundle into the cache, then leave (warm a host's cache before a
    /// big job).
    #[arg(long, conflicts_with = "no_cache")]
    prefetch: bool,
}

/// The worker's cache folder when none is given.
fn default_cache_dir() -> Option<PathBuf> {
    let var = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    var("TESSERA_CACHE")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("tessera")))
        .or_else(|| var("HOME").map(|d| d.join(".cache").join("tessera")))
}

/// The token workers must present: the one given; else, for a coordinator reachable beyond
/// loopback (`exposed`), the one kept in its state folder or a new one; else none.
fn choose_token(
    given: &Option<String>,
    exposed: bool,
    state_dir: Option<&std::path::Path>,
    listen: &SocketAddr,
) -> Result<Option<String>> {
    Ok(match given.clone().filter(|t| !t.is_empty()) {
        Some(t) => Some(t),
        None if exposed => Some(generated_token(state_dir, listen)?),
        None => None,
    })
}

/// The token of a coordinator listening beyond loopback with none given: the one kept in its
/// state folder, or a new one kept there (without a state folder: a new one each run).
fn generated_token(state_dir: Option<&std::path::Path>, listen: &SocketAddr) -> Result<String> {
    let (token, new, kept) = match state_dir {
        Some(dir) => {
            let (t, new) = tessera_coordinator::persistent_token(dir)
                .with_context(|| format!("cannot keep a token in {}", dir.display()))?;
            (t, new, Some(dir.join(tessera_coordinator::TOKEN_FILE)))
        }
        None => (tessera_coordinator::generate_token()?, true, None),
    };
    let file = kept
        .as_ref()
        .map_or_else(String::new, |p| p.display().to_string());
    let whence = match (&kept, new) {
        (Some(p), true) => format!("generated one and keep it in {}", p.display()),
        (Some(p), false) => format!("using the one kept in {}", p.display()),
        (None, _) => "generated one for this run (no state folder keeps it)".to_string(),
    };
    emit!(false, "token", { token_file = %file, generated = new, },
        "listening on {listen} with no --token: {whence}; start workers with --token {token} (or TESSERA_TOKEN={token})");
    Ok(token)
}

pub fn runtime() -> Result<tokio::runtime::Runtime> {
    // Two async threads are plenty: rendering runs on rayon, never on these.
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

fn worker_name() -> String {
    // The kernel's host name (a container's own), else the file.
    let host = ["/proc/sys/kernel/hostname", "/etc/hostname"]
        .iter()
        .find_map(|f| std::fs::read_to_string(f).ok())
        .map(|h| h.trim().to_string())
        .unwrap_or_default();
    let host = if host.is_empty() {
        "worker".to_string()
    } else {
        host
    };
    // The process id alone is not unique: every container's first process is pid 1.
    let suffix = tessera_coordinator::generate_token()
        .map_or_else(|_| String::new(), |t| format!(":{}", &t[..4]));
    format!("{host}:{}{suffix}", std::process::id())
}

/// A watch channel counting Ctrl-Cs and SIGTERMs.
fn interrupts() -> watch::Receiver<u32> {
    let (tx, rx) = watch::channel(0u32);
    tokio::spawn(async move {
        // SIGTERM is what systemd, Kubernetes and Slurm send: it drains like Ctrl-C.
        #[cfg(unix)]
        let mut term =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
        loop {
            #[cfg(unix)]
            let got = tokio::select! {
                r = tokio::signal::ctrl_c() => r.is_ok(),
                r = async {
                    match term.as_mut() {
                        Some(t) => t.recv().await,
                        None => std::future::pending().await,
                    }
                } => r.is_some(),
            };
            #[cfg(not(unix))]
            let got = tokio::signal::ctrl_c().await.is_ok();
            if !got {
                break;
            }
            tx.send_modify(|n| *n += 1);
        }
    });
    rx
}

/// The end of a job in words and fields (`job.finished`, or `job.stopped` when interrupted;
/// `job.already_complete` when the output held the finished image).
fn print_summary(summary: &JobSummary, settings: &RenderSettings, (width, height): (u32, u32)) {
    if summary.already_complete {
        emit!(false, "job.already_complete", {
            job_id = %summary.job_id,
            output = %summary.output.display(),
        }, "{} holds this image finished already ({} spp): nothing to do (--fresh renders it again)",
            summary.output.display(), summary.samples_done / (width as u64 * height as u64).max(1));
        return;
    }
    let percent = 100.0 * summary.samples_done as f64 / summary.total_samples.max(1) as f64;
    if !summary.complete && summary.samples_done == 0 {
        emit!(true, "job.stopped", {
            job_id = %summary.job_id,
            output = %summary.output.display(),
            samples_done = 0,
            total = summary.total_samples,
        }, "stopped before any sample was merged: no image written");
        return;
    }
    if !summary.complete {
        emit!(true, "job.stopped", {
            job_id = %summary.job_id,
            output = %summary.output.display(),
            samples_done = summary.samples_done,
            total = summary.total_samples,
        }, "stopped: wrote the current image to {} ({percent:.1} % of the samples); run the same command again to resume", summary.output.display());
        return;
    }
    if summary.resumed_batches > 0 {
        emit!(false, "job.resumed", { batches = summary.resumed_batches, },
            "resumed: {} batches came from the journal", summary.resumed_batches);
    }
    let secs = summary.seconds.max(1e-9);
    let c = summary.counters;
    let msamples = summary.stats.paths as f64 / secs / 1e6;
    let mrays = summary.stats.rays as f64 / secs / 1e6;
    emit!(false, "job.finished", {
        job_id = %summary.job_id,
        output = %summary.output.display(),
        width,
        height,
        spp = settings.spp,
        seconds = secs,
        msamples_per_second = msamples,
        mrays_per_second = mrays,
        merged = c.merged,
        duplicates_dropped = c.duplicates_dropped,
        rejected = c.rejected,
        leases_expired = c.leases_expired,
        resumed_batches = summary.resumed_batches,
    },
        "rendered {}: {width}x{height}, {} spp, {} light sampler, {} sampler, {secs:.2} s, {msamples:.2} Msamples/s, {mrays:.2} Mrays/s; {} batches merged, {} duplicates dropped, {} rejected, {} leases expired",
        summary.output.display(),
        settings.spp,
        settings.light_sampler,
        settings.sampler,
        c.merged,
        c.duplicates_dropped,
        c.rejected,
        c.leases_expired,
    );
    if summary.stats.non_finite > 0 {
        emit!(true, "job.non_finite", { samples = summary.stats.non_finite, },
            "{} sample(s) were not finite and were counted as black", summary.stats.non_finite);
    }
}

/// Render a job with an in-process coordinator and one in-process worker over loopback.
#[allow(clippy::too_many_arguments)]
pub fn render_embedded(
    bundle: Bundle,
    scene: Arc<Scene>,
    settings: RenderSettings,
    plan: &PlanArgs,
    state: &StateArgs,
    output: (PathBuf, Option<PathBuf>),
    threads: usize,
    show_progress: bool,
    frame: Option<u32>,
) -> Result<JobSummary> {
    let rt = runtime()?;
    let console = Console::new(show_progress, Mode::Embedded);
    let result = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .context("cannot listen on loopback")?;
        let url = format!("http://{}", listener.local_addr()?);
        let hash = bundle.content_hash();
        let mut job = one_job(
            bundle,
            (scene.width, scene.height),
            settings,
            plan,
            state,
            output,
        );
        job.frame = frame;
        let service = ServiceConfig {
            store: None,
            token: None,
            tls: None,
            chunk_bytes: tessera_job::bundle::DEFAULT_CHUNK_BYTES,
            checkpoint: state.checkpoint(),
            keep_finished: None,
        };
        // The embedded worker never sees Ctrl-C: the coordinator stops and writes the current
        // image; the worker goes with the process.
        let (_keep, worker_interrupts) = watch::channel(0u32);
        let coordinator = tokio::spawn(tessera_coordinator::run_one(
            listener,
            None,
            service,
            job,
            console.events(),
            interrupted(),
        ));
        let worker = tokio::spawn(tessera_worker::run(
            WorkerConfig {
                coordinator: url,
                threads,
                name: "embedded".to_string(),
                events: worker_events(true),
                preloaded: Some((hash, scene)),
                token: None,
                ca: None,
                cache: None,
                prefetch_only: false,
            },
            worker_interrupts,
        ));
        let summary = coordinator.await.context("the coordinator task failed")??;
        worker.abort();
        Ok::<_, anyhow::Error>(summary)
    });
    console.finish();
    result
}

pub fn coordinator(args: CoordinatorArgs) -> Result<()> {
    if args.scene.is_none() && (args.state.state.is_some() || args.http.is_some()) {
        return service(args);
    }
    // Checked, never built: the coordinator does not render.
    let (bundle, scene) =
        crate::local::load_description(args.scene.as_deref(), &args.defines.define)?;
    let settings = args.settings.apply(scene.settings);
    let output = output_paths(args.output.clone(), &scene.name)?;
    // One job: a still, or one frame of an animated scene.
    let frame = match (&scene.animation, args.frame) {
        (None, None) => None,
        (None, Some(_)) => bail!("--frame: {} has no [animation]", scene.name),
        (Some(a), None) => bail!(
            "{} is animated (frames {}..={}): serve one frame with --frame N, or the whole shot with a long-lived coordinator (tessera submit)",
            scene.name,
            a.first,
            a.last
        ),
        (Some(a), Some(f)) if !a.contains(f) => bail!(
            "--frame {f} is outside {}'s [animation].frames {}..={}",
            scene.name,
            a.first,
            a.last
        ),
        (Some(_), Some(f)) => Some(f),
    };
    let rt = runtime()?;
    let console = Console::new(true, Mode::OneJob);
    let summary = rt.block_on(async {
        let (listener, http) = bind(&args).await?;
        emit!(false, "job", {
            scene = %scene.name,
            width = scene.width,
            height = scene.height,
            spp = settings.spp,
            tile = args.plan.tile,
            batch_spp = args.plan.batch_spp,
        }, "job: {} ({}x{}, {} spp, tile {}, {} spp a batch)",
            scene.name, scene.width, scene.height, settings.spp, args.plan.tile, args.plan.batch_spp);
        let mut job = one_job(
            bundle,
            (scene.width, scene.height),
            settings,
            &args.plan,
            &args.state,
            output,
        );
        job.frame = frame;
        let service = service_config(&args, None, job.state_dir.as_deref())?;
        Ok::<_, anyhow::Error>(
            tessera_coordinator::run_one(
                listener,
                http,
                service,
                job,
                console.events(),
                interrupted(),
            )
            .await?,
        )
    });
    console.finish();
    let summary = summary?;
    print_summary(&summary, &settings, (scene.width, scene.height));
    if !summary.complete {
        std::process::exit(130);
    }
    Ok(())
}

/// The coordinator's listeners: gRPC on `--listen`, the dashboard on `--http`.
async fn bind(
    args: &CoordinatorArgs,
) -> Result<(tokio::net::TcpListener, Option<tokio::net::TcpListener>)> {
    let listener = tokio::net::TcpListener::bind(args.listen)
        .await
        .with_context(|| format!("cannot listen on {}", args.listen))?;
    let http = match args.http {
        Some(a) => Some(
            tokio::net::TcpListener::bind(a)
                .await
                .with_context(|| format!("cannot listen on {a} (--http)"))?,
        ),
        None => None,
    };
    Ok((listener, http))
}

/// The service's set-up from the coordinator's flags: `store` for a long-lived one; the token
/// kept in `token_dir` when one is generated.
fn service_config(
    args: &CoordinatorArgs,
    store: Option<PathBuf>,
    token_dir: Option<&std::path::Path>,
) -> Result<ServiceConfig> {
    let exposed =
        !args.listen.ip().is_loopback() || args.http.is_some_and(|a| !a.ip().is_loopback());
    Ok(ServiceConfig {
        store,
        token: choose_token(&args.token, exposed, token_dir, &args.listen)?,
        tls: read_tls(&args.tls_cert, &args.tls_key)?,
        chunk_bytes: args.chunk_bytes as usize,
        checkpoint: args.state.checkpoint(),
        keep_finished: args.keep_finished,
    })
}

/// The TLS certificate and key the flags name, read.
fn read_tls(cert: &Option<PathBuf>, key: &Option<PathBuf>) -> Result<Option<(Vec<u8>, Vec<u8>)>> {
    Ok(match (cert, key) {
        (Some(c), Some(k)) => Some((
            std::fs::read(c).with_context(|| format!("cannot read {}", c.display()))?,
            std::fs::read(k).with_context(|| format!("cannot read {}", k.display()))?,
        )),
        _ => None,
    })
}

/// `tessera coordinator --listen ADDR --state DIR [--http ADDR]`: the long-lived service.
fn service(args: CoordinatorArgs) -> Result<()> {
    let state_dir = args
        .state
        .state
        .clone()
        .context("a long-lived coordinator keeps its queue in --state DIR: pass one")?;
    if args.state.fresh || args.state.no_journal || args.output.is_some() {
        anyhow::bail!(
            "--fresh, --no-journal and -o are for a one-job coordinator (give a scene); a long-lived one keeps every job in --state and tessera fetch writes their images"
        );
    }
    let rt = runtime()?;
    let console = Console::new(false, Mode::Service);
    rt.block_on(async {
        let (listener, http) = bind(&args).await?;
        let mut config = service_config(&args, Some(state_dir.clone()), Some(&state_dir))?;
        // A queue's journals are compacted at least every second.
        config.checkpoint = Some(
            config
                .checkpoint
                .unwrap_or_default()
                .max(std::time::Duration::from_secs(1)),
        );
        tessera_coordinator::serve_queue(listener, http, config, console.events(), interrupted())
            .await?;
        Ok::<_, anyhow::Error>(())
    })?;
    console.finish();
    emit!(
        false,
        "service.stopped",
        {},
        "coordinator stopped; its queue is kept for the next start"
    );
    Ok(())
}

pub fn worker(args: WorkerArgs) -> Result<()> {
    let threads = args.threads.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |n| n as usize,
    );
    let cache = if args.no_cache {
        None
    } else {
        let dir = args.cache.clone().or_else(default_cache_dir).context(
            "no cache folder: pass --cache DIR (or --no-cache), or set TESSERA_CACHE or HOME",
        )?;
        Some(
            tessera_worker::cache::ChunkCache::open(
                &dir,
                args.cache_max_mb.saturating_mul(1 << 20),
            )
            .map_err(anyhow::Error::msg)?,
        )
    };
    let rt = runtime()?;
    let summary = rt.block_on(async {
        let config = WorkerConfig {
            coordinator: args.coordinator.clone(),
            threads,
            name: args.name.clone().unwrap_or_else(worker_name),
            events: worker_events(false),
            preloaded: None,
            token: args.token.clone().filter(|t| !t.is_empty()),
            ca: match &args.ca {
                Some(p) => {
                    Some(std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?)
                }
                None => None,
            },
            cache,
            prefetch_only: args.prefetch,
        };
        Ok::<_, anyhow::Error>(tessera_worker::run(config, interrupts()).await?)
    })?;
    let why = match summary.reason {
        StopReason::JobDone => "the job is complete",
        StopReason::Interrupted => "interrupted",
        StopReason::Prefetched => "the scene is in the cache",
    };
    let busy = 100.0 * summary.busy(threads);
    emit!(false, "worker.done", {
        reason = why,
        batches = summary.batches,
        samples = summary.samples,
        seconds = summary.seconds,
        busy_percent = busy,
    },
        "worker done ({why}): {} batches, {:.2} Msamples in {:.1} s, render threads busy {busy:.1} %",
        summary.batches,
        summary.samples as f64 / 1e6,
        summary.seconds,
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
pub fn render(
    scene_path: Option<&std::path::Path>,
    defines: &[(String, String)],
    settings_args: &SettingsArgs,
    plan: &PlanArgs,
    state: &StateArgs,
    output: Option<PathBuf>,
    threads: Option<u32>,
    frames: &FrameArgs,
) -> Result<()> {
    let threads = threads.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |n| n as usize,
    );
    // A numbered series: each frame its own scene file (its own BVH).
    if let Some(pattern) = scene_path.filter(|p| crate::frames::is_numbered(p)) {
        let numbers = frames.series(pattern)?;
        let name = pattern
            .file_stem()
            .map_or_else(|| "frame".into(), |s| s.to_string_lossy().replace('#', ""));
        let name = name.trim_end_matches(['.', '_', '-']).to_string();
        let outputs = crate::frames::frame_outputs(output.as_deref(), &name, &numbers)?;
        check_frame_state(state, outputs.len())?;
        for (frame, out) in outputs {
            let file = crate::frames::frame_path(pattern, frame);
            let (bundle, scene) = crate::local::load_bundle_and_scene(Some(&file), defines)?;
            crate::frames::check_series_file(&file, scene.animation.as_ref())?;
            let settings = settings_args.apply(scene.settings);
            let job = (bundle, Arc::new(scene), Some(frame));
            render_frame(job, settings, plan, state, Some(out), threads)?;
        }
        return Ok(());
    }
    let (bundle, scene) = crate::local::load_bundle_and_scene(scene_path, defines)?;
    let settings = settings_args.apply(scene.settings);
    let shown = scene_path.map_or_else(|| "the default scene".into(), |p| p.display().to_string());
    let Some(numbers) = frames.of_scene(&shown, scene.animation.as_ref())? else {
        let scene = Arc::new(scene);
        return render_frame(
            (bundle, scene, None),
            settings,
            plan,
            state,
            output,
            threads,
        );
    };
    let outputs = crate::frames::frame_outputs(output.as_deref(), &scene.name, &numbers)?;
    check_frame_state(state, outputs.len())?;
    // One scene (one BVH) for every frame: only the camera moves.
    let scene = Arc::new(scene);
    for (frame, out) in outputs {
        let job = (bundle.clone(), scene.clone(), Some(frame));
        render_frame(job, settings, plan, state, Some(out), threads)?;
    }
    Ok(())
}

/// Each frame keeps its own journal beside its own image: one `--state` cannot hold them.
fn check_frame_state(state: &StateArgs, frames: usize) -> Result<()> {
    if state.state.is_some() && frames > 1 {
        bail!(
            "--state names one job's journal; each of these {frames} frames keeps its own beside its image (OUT.exr.tessera/): leave --state out"
        );
    }
    Ok(())
}

/// Render one image (a still, or one frame) on this machine; exits 130 when interrupted.
fn render_frame(
    (bundle, scene, frame): (Bundle, Arc<Scene>, Option<u32>),
    settings: RenderSettings,
    plan: &PlanArgs,
    state: &StateArgs,
    output: Option<PathBuf>,
    threads: usize,
) -> Result<()> {
    let output = output_paths(output, &scene.name)?;
    let size = (scene.width, scene.height);
    let summary = render_embedded(
        bundle, scene, settings, plan, state, output, threads, true, frame,
    )?;
    print_summary(&summary, &settings, size);
    if !summary.complete {
        std::process::exit(130);
    }
    Ok(())
}
