//! The operator's commands for a long-lived coordinator: `tessera submit`, `jobs`, `cancel`,
//! `pause`, `resume`, `priority` and `fetch`. Each is one or a few calls of the queue service.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use tessera_job::exr;
use tessera_proto::auth::TokenInterceptor;
use tessera_proto::queue_client::QueueClient;
use tessera_proto::{
    BundleChunk, ControlJobRequest, FetchImageRequest, FrameOrder, JobAction, JobInfo,
    ListJobsReply, ListJobsRequest, MissingChunksRequest, SubmitJobRequest, SubmitShotRequest,
};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

use crate::args::SettingsArgs;
use crate::farm::{PlanArgs, runtime};
use crate::frames::FrameArgs;

/// Where the coordinator is and how to talk to it.
#[derive(Args, Clone, Debug)]
pub struct ConnectArgs {
    /// The coordinator's URL.
    #[arg(
        long,
        env = "TESSERA_COORDINATOR",
        default_value = "http://127.0.0.1:7878"
    )]
    coordinator: String,
    /// The coordinator's shared token.
    #[arg(long, env = "TESSERA_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// PEM certificate of the authority that signed the coordinator's TLS certificate (use an
    /// https:// URL).
    #[arg(long)]
    ca: Option<PathBuf>,
}

type Client = QueueClient<InterceptedService<Channel, TokenInterceptor>>;

impl ConnectArgs {
    async fn client(&self) -> Result<Client> {
        let ca = match &self.ca {
            Some(p) => {
                Some(std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?)
            }
            None => None,
        };
        let channel = tessera_worker::connect_channel(&self.coordinator, ca.as_deref())
            .await
            .map_err(|e| anyhow!("{e}"))?;
        let token = TokenInterceptor::new(self.token.as_deref().filter(|t| !t.is_empty()))
            .map_err(|e| anyhow!("{e}"))?;
        Ok(QueueClient::with_interceptor(channel, token)
            .max_decoding_message_size(64 << 20)
            .max_encoding_message_size(80 << 20))
    }
}

/// A failed call in words: the coordinator's message, or what to do about a missing service.
fn call_failed(what: &str, s: tonic::Status) -> anyhow::Error {
    match s.code() {
        tonic::Code::Unimplemented => anyhow!(
            "{what}: this coordinator serves one job and has no queue; start a long-lived one with tessera coordinator --listen ADDR --state DIR"
        ),
        _ => anyhow!("{what}: {}", s.message()),
    }
}

#[derive(Args)]
pub struct SubmitArgs {
    /// Scene file (TOML, or Mitsuba 3 XML), or a numbered series of them (`shot/frame.####.toml` with --frames).
    /// Absent: the embedded Cornell box.
    scene: Option<PathBuf>,
    #[command(flatten)]
    defines: crate::args::DefineArgs,
    #[command(flatten)]
    connect: ConnectArgs,
    #[command(flatten)]
    settings: SettingsArgs,
    #[command(flatten)]
    plan: PlanArgs,
    #[command(flatten)]
    frames: FrameArgs,
    /// The order a shot's frames are rendered in: in-order, or first-last-middle (those three
    /// first, so that a broken shot shows early, then the rest in order).
    #[arg(long, default_value = "in-order", value_parser = parse_order)]
    order: FrameOrder,
    /// Higher runs first; jobs of equal priority share the workers.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    priority: i32,
    /// A name for the job list (the scene's name by default).
    #[arg(long)]
    name: Option<String>,
    /// Wait for the job to finish, then write its image to -o (a shot's: -o NAME.####.exr).
    #[arg(long, requires = "output")]
    wait: bool,
    /// With --wait: where the final EXR goes.
    #[arg(short, long, requires = "wait")]
    output: Option<PathBuf>,
    /// Size of the chunks the bundle is uploaded in (bytes); chunks the coordinator holds
    /// already are not uploaded again.
    #[arg(long, default_value_t = tessera_job::bundle::DEFAULT_CHUNK_BYTES as u32,
          value_parser = clap::value_parser!(u32).range(1..=(64 << 20)))]
    chunk_bytes: u32,
}

fn parse_order(s: &str) -> Result<FrameOrder, String> {
    match s {
        "in-order" => Ok(FrameOrder::InOrder),
        "first-last-middle" => Ok(FrameOrder::FirstLastMiddle),
        _ => Err(format!("{s:?}: expected in-order | first-last-middle")),
    }
}

/// What a submission uploaded: chunks and bytes sent, of the distinct chunks its bundles name.
#[derive(Default)]
struct Uploaded {
    chunks: u64,
    bytes: u64,
    distinct: std::collections::HashSet<tessera_job::bundle::ChunkHash>,
}

/// Upload the chunks of `bundle` the coordinator lacks (streamed from the bundle, a chunk at a
/// time: the upload holds no second copy); returns its manifest.
async fn upload(
    client: &mut Client,
    bundle: &std::sync::Arc<tessera_job::Bundle>,
    chunk_bytes: usize,
    uploaded: &mut Uploaded,
) -> Result<tessera_job::bundle::Manifest> {
    let manifest = bundle.manifest(chunk_bytes);
    let distinct = manifest.distinct_chunks();
    // Chunks an earlier frame of this submission sent are not asked about again.
    let fresh: Vec<_> = distinct
        .iter()
        .filter(|(h, _, _)| uploaded.distinct.insert(*h))
        .copied()
        .collect();
    if fresh.is_empty() {
        return Ok(manifest);
    }
    let missing = client
        .missing_chunks(MissingChunksRequest {
            chunks: fresh.iter().map(|d| d.0.to_vec()).collect(),
        })
        .await
        .map_err(|s| call_failed("asking which chunks the coordinator lacks", s))?
        .into_inner()
        .chunks;
    let missing: std::collections::HashSet<Vec<u8>> = missing.into_iter().collect();
    let upload: Vec<(tessera_job::bundle::ChunkHash, usize, usize)> = fresh
        .into_iter()
        .filter(|(h, _, _)| missing.contains(h.as_slice()))
        .collect();
    if upload.is_empty() {
        return Ok(manifest);
    }
    uploaded.chunks += upload.len() as u64;
    uploaded.bytes += upload
        .iter()
        .map(|&(_, f, c)| manifest.chunk_range(f, c).len() as u64)
        .sum::<u64>();
    let (bundle, for_chunks) = (bundle.clone(), manifest.clone());
    let chunks = upload.into_iter().map(move |(h, f, c)| {
        let contents = bundle
            .file(&for_chunks.files[f].path)
            .expect("the manifest's file");
        BundleChunk {
            hash: h.to_vec(),
            data: contents[for_chunks.chunk_range(f, c)].to_vec(),
        }
    });
    client
        .put_chunks(tokio_stream::iter(chunks))
        .await
        .map_err(|s| call_failed("uploading the scene", s))?;
    Ok(manifest)
}

/// A submission of `manifest` with the command's settings and plan.
fn job_request(
    args: &SubmitArgs,
    manifest: &tessera_job::bundle::Manifest,
    settings: &tessera_job::RenderSettings,
    frame: Option<u32>,
) -> SubmitJobRequest {
    SubmitJobRequest {
        manifest: Some(manifest.into()),
        settings: Some(settings.into()),
        tile_size: args.plan.tile,
        batch_spp: args.plan.batch_spp,
        priority: args.priority,
        name: args.name.clone().unwrap_or_default(),
        frame,
    }
}

pub fn submit(args: SubmitArgs) -> Result<()> {
    if let Some(out) = &args.output {
        check_output(&crate::frames::frame_path(out, 0), false)?;
    }
    let rt = runtime()?;
    rt.block_on(async {
        let mut client = args.connect.client().await?;
        let mut uploaded = Uploaded::default();
        let chunk_bytes = args.chunk_bytes as usize;
        let series = args
            .scene
            .as_deref()
            .filter(|p| crate::frames::is_numbered(p));
        // A shot: its frames' submissions (a series uploads each frame's files; those they share
        // go once).
        let frames: Vec<SubmitJobRequest> = if let Some(pattern) = series {
            let mut frames = Vec::new();
            for frame in args.frames.series(pattern)? {
                let file = crate::frames::frame_path(pattern, frame);
                let (bundle, scene) =
                    crate::local::load_description(Some(&file), &args.defines.define)?;
                crate::frames::check_series_file(&file, scene.animation.as_ref())?;
                let settings = args.settings.apply(scene.settings);
                let manifest = upload(
                    &mut client,
                    &std::sync::Arc::new(bundle),
                    chunk_bytes,
                    &mut uploaded,
                )
                .await?;
                frames.push(job_request(&args, &manifest, &settings, Some(frame)));
            }
            frames
        } else {
            let (bundle, scene) =
                crate::local::load_description(args.scene.as_deref(), &args.defines.define)?;
            let settings = args.settings.apply(scene.settings);
            let shown = args
                .scene
                .as_ref()
                .map_or_else(|| "the default scene".into(), |p| p.display().to_string());
            let numbers = args.frames.of_scene(&shown, scene.animation.as_ref())?;
            let manifest = upload(
                &mut client,
                &std::sync::Arc::new(bundle),
                chunk_bytes,
                &mut uploaded,
            )
            .await?;
            let Some(numbers) = numbers else {
                let request = job_request(&args, &manifest, &settings, None);
                return submit_still(&mut client, &args, request, &uploaded).await;
            };
            numbers
                .into_iter()
                .map(|f| job_request(&args, &manifest, &settings, Some(f)))
                .collect()
        };
        submit_shot(&mut client, &args, frames, &uploaded).await
    })
}

/// Queue one still (and with --wait, fetch its image).
async fn submit_still(
    client: &mut Client,
    args: &SubmitArgs,
    request: SubmitJobRequest,
    uploaded: &Uploaded,
) -> Result<()> {
    let reply = client
        .submit_job(request)
        .await
        .map_err(|s| call_failed("submitting the job", s))?
        .into_inner();
    let job = reply
        .job
        .ok_or_else(|| anyhow!("the coordinator returned no job"))?;
    let what = if reply.existing {
        format!("was in the queue already ({})", job.state)
    } else {
        format!("queued at priority {}", job.priority)
    };
    crate::log::emit!(false, "job.submitted", {
        job_id = %job.job_id,
        existing = reply.existing,
        uploaded_chunks = uploaded.chunks,
        uploaded_bytes = uploaded.bytes,
    }, "job {} ({}, {}x{}, {} spp) {what}; uploaded {} of {} chunks ({} bytes)",
        short(&job.job_id), job.name, job.width, job.height, job.spp, uploaded.chunks,
        uploaded.distinct.len(), uploaded.bytes);
    println!("{}", job.job_id);
    if let (true, Some(out)) = (args.wait, &args.output) {
        let done = wait_for(client, &job.job_id).await?;
        if done.state != "done" {
            bail!(
                "job {} was {} before it finished{}",
                short(&job.job_id),
                done.state,
                failures_text(&done)
            );
        }
        fetch_to(client, &job.job_id, out).await?;
    }
    Ok(())
}

/// Queue a shot (and with --wait, fetch every frame's image).
async fn submit_shot(
    client: &mut Client,
    args: &SubmitArgs,
    frames: Vec<SubmitJobRequest>,
    uploaded: &Uploaded,
) -> Result<()> {
    let count = frames.len();
    if let Some(out) = &args.output {
        // Before anything is queued: one image a frame needs a numbered -o.
        let numbers: Vec<u32> = frames.iter().filter_map(|f| f.frame).collect();
        crate::frames::frame_outputs(Some(out), "NAME", &numbers)?;
    }
    let reply = client
        .submit_shot(SubmitShotRequest {
            frames,
            order: args.order as i32,
            priority: args.priority,
            name: args.name.clone().unwrap_or_default(),
        })
        .await
        .map_err(|s| call_failed("submitting the shot", s))?
        .into_inner();
    let first = reply
        .frames
        .first()
        .ok_or_else(|| anyhow!("the coordinator returned no frame"))?;
    let what = if reply.existing {
        "was in the queue already".to_string()
    } else {
        format!("queued at priority {}", first.priority)
    };
    crate::log::emit!(false, "shot.submitted", {
        shot_id = %reply.shot_id,
        frames = count as u64,
        existing = reply.existing,
        uploaded_chunks = uploaded.chunks,
        uploaded_bytes = uploaded.bytes,
    }, "shot {} ({}, {count} frames of {}x{}, {} spp) {what}; uploaded {} of {} chunks ({} bytes)",
        short(&reply.shot_id), first.name, first.width, first.height, first.spp,
        uploaded.chunks, uploaded.distinct.len(), uploaded.bytes);
    println!("{}", reply.shot_id);
    if let (true, Some(out)) = (args.wait, &args.output) {
        let frames = wait_for_shot(client, &reply.shot_id).await?;
        if let Some(f) = frames.iter().find(|f| f.state != "done") {
            bail!(
                "frame {} of shot {} was {} before it finished{}",
                f.frame.unwrap_or(0),
                short(&reply.shot_id),
                f.state,
                failures_text(f)
            );
        }
        let numbers: Vec<u32> = frames.iter().filter_map(|f| f.frame).collect();
        let name = first.name.clone();
        for ((_, path), f) in crate::frames::frame_outputs(Some(out), &name, &numbers)?
            .into_iter()
            .zip(&frames)
        {
            fetch_to(client, &f.job_id, &path).await?;
        }
    }
    Ok(())
}

/// Poll the job list until every frame of the shot has ended; its frames in frame order.
async fn wait_for_shot(client: &mut Client, shot: &str) -> Result<Vec<JobInfo>> {
    loop {
        let list = list(client).await?;
        let mut frames: Vec<JobInfo> = list
            .jobs
            .into_iter()
            .filter(|j| j.shot_id == shot)
            .collect();
        if frames.is_empty() {
            bail!("shot {} is no longer in the queue", short(shot));
        }
        if frames
            .iter()
            .all(|f| matches!(f.state.as_str(), "done" | "cancelled" | "failed"))
        {
            frames.sort_by_key(|f| f.frame);
            return Ok(frames);
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

/// `: why workers failed it` for a job any worker failed, else nothing.
fn failures_text(job: &JobInfo) -> String {
    if job.failures.is_empty() {
        return String::new();
    }
    let reasons: Vec<String> = job
        .failures
        .iter()
        .map(|f| format!("{}: {}: {}", f.worker, f.reason, f.message))
        .collect();
    format!(": {}", reasons.join("; "))
}

/// Poll the job list until the job is done, cancelled or failed.
async fn wait_for(client: &mut Client, id: &str) -> Result<JobInfo> {
    loop {
        let list = list(client).await?;
        let job = list
            .jobs
            .into_iter()
            .find(|j| j.job_id == id)
            .ok_or_else(|| anyhow!("job {} is no longer in the queue", short(id)))?;
        if job.state == "done" || job.state == "cancelled" || job.state == "failed" {
            return Ok(job);
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

async fn list(client: &mut Client) -> Result<ListJobsReply> {
    Ok(client
        .list_jobs(ListJobsRequest {})
        .await
        .map_err(|s| call_failed("listing the jobs", s))?
        .into_inner())
}

/// An output the fetch may write: a new file, or an image tessera wrote (`--overwrite`: any).
fn check_output(out: &std::path::Path, overwrite: bool) -> Result<()> {
    if out
        .extension()
        .is_none_or(|e| !e.eq_ignore_ascii_case("exr"))
    {
        bail!("-o {}: name the image NAME.exr", out.display());
    }
    if out.is_dir() {
        bail!("-o {} is a folder: name a file in it", out.display());
    }
    if out.exists() && !overwrite && !matches!(exr::read_stamp(out), Ok(Some(_))) {
        bail!(
            "{} exists and is not an image tessera wrote: choose another -o, or pass --overwrite",
            out.display()
        );
    }
    Ok(())
}

/// Fetch a job's current image into `out` (atomically).
async fn fetch_to(client: &mut Client, id: &str, out: &std::path::Path) -> Result<()> {
    let mut stream = client
        .fetch_image(FetchImageRequest {
            job_id: id.to_string(),
        })
        .await
        .map_err(|s| call_failed("fetching the image", s))?
        .into_inner();
    let mut bytes = Vec::new();
    while let Some(piece) = stream
        .message()
        .await
        .map_err(|s| call_failed("fetching the image", s))?
    {
        bytes.extend_from_slice(&piece.data);
    }
    exr::write_atomically(out, |w| std::io::Write::write_all(w, &bytes))
        .with_context(|| format!("cannot write {}", out.display()))?;
    crate::log::emit!(false, "image.fetched", { output = %out.display(), bytes = bytes.len() as u64, },
        "wrote {} ({} bytes)", out.display(), bytes.len());
    Ok(())
}

fn short(id: &str) -> &str {
    tessera_job::identity::short_id(id)
}

#[derive(Args)]
pub struct JobsArgs {
    #[command(flatten)]
    connect: ConnectArgs,
    /// One JSON object: every job (a shot's frames each) and worker with all their fields.
    #[arg(long)]
    json: bool,
    /// List every frame of each shot under it.
    #[arg(long)]
    expand: bool,
}

fn duration(secs: f64) -> String {
    if secs < 0.0 || !secs.is_finite() {
        return "-".into();
    }
    crate::console::eta_text(secs)
}

pub fn jobs(args: JobsArgs) -> Result<()> {
    let rt = runtime()?;
    let reply = rt.block_on(async { list(&mut args.connect.client().await?).await })?;
    if args.json {
        let jobs: Vec<_> = reply
            .jobs
            .iter()
            .map(|j| {
                serde_json::json!({
                    "id": j.job_id, "name": j.name, "state": j.state, "priority": j.priority,
                    "width": j.width, "height": j.height, "spp": j.spp,
                    "samples_done": j.samples_done, "samples_total": j.samples_total,
                    "workers": j.workers, "samples_per_second": j.samples_per_second,
                    "eta_seconds": (j.eta_seconds >= 0.0).then_some(j.eta_seconds),
                    "submitted_unix": j.submitted_unix,
                    "shot_id": (!j.shot_id.is_empty()).then_some(&j.shot_id),
                    "frame": j.frame,
                    "failures": j.failures.iter().map(|f| serde_json::json!({
                        "worker": f.worker, "reason": f.reason, "message": f.message,
                        "count": f.count,
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        let workers: Vec<_> = reply
            .workers
            .iter()
            .map(|w| {
                serde_json::json!({
                    "id": w.worker_id, "name": w.name, "address": w.address,
                    "threads": w.threads, "samples_per_second": w.samples_per_second,
                    "busy": w.busy, "silent_seconds": w.silent_seconds,
                    "batches_held": w.batches_held,
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({ "jobs": jobs, "workers": workers })
        );
        return Ok(());
    }
    println!(
        "{:<12}  {:<20}  {:<9}  {:>4}  {:>6}  {:>9}  {:>14}  {:>7}  {:>8}  {:>7}",
        "ID", "NAME", "STATE", "PRI", "DONE", "FRAMES", "SPP", "WORKERS", "MS/S", "ETA"
    );
    let line = |j: &JobInfo, id: String, frames: String| {
        let percent = 100.0 * j.samples_done as f64 / j.samples_total.max(1) as f64;
        let pixels = (j.width as u64 * j.height as u64).max(1);
        // A shot's samples a pixel are its frames' average.
        let per_frame = if j.spp > 0 {
            (j.samples_total / pixels / j.spp as u64).max(1)
        } else {
            1
        };
        println!(
            "{:<12}  {:<20}  {:<9}  {:>4}  {:>5.1}%  {:>9}  {:>14}  {:>7}  {:>8.2}  {:>7}",
            id,
            j.name.chars().take(20).collect::<String>(),
            j.state,
            j.priority,
            percent,
            frames,
            format!("{}/{}", j.samples_done / pixels / per_frame, j.spp),
            j.workers,
            j.samples_per_second / 1e6,
            duration(j.eta_seconds)
        );
    };
    for item in tessera_proto::shots::group(&reply.jobs) {
        match item {
            tessera_proto::shots::Listed::Still(j) => line(j, short(&j.job_id).into(), "-".into()),
            tessera_proto::shots::Listed::Shot(summary, frames) => {
                let done = tessera_proto::shots::frames_done(&frames);
                line(
                    &summary,
                    short(&summary.job_id).into(),
                    format!("{done}/{}", frames.len()),
                );
                if args.expand {
                    for f in frames {
                        line(f, format!("  {}", f.frame.unwrap_or(0)), "".into());
                    }
                }
            }
        }
    }
    for j in reply.jobs.iter().filter(|j| !j.failures.is_empty()) {
        println!();
        println!("{} ({}) failed on:", short(&j.job_id), j.name);
        for f in &j.failures {
            println!(
                "  {} ({}, {} time(s)): {}",
                f.worker, f.reason, f.count, f.message
            );
        }
    }
    if !reply.workers.is_empty() {
        println!();
        println!(
            "{:<6}  {:<28}  {:<21}  {:>7}  {:>8}  {:>5}  {:>9}",
            "WORKER", "NAME", "ADDRESS", "THREADS", "MS/S", "BUSY", "LAST SEEN"
        );
        for w in &reply.workers {
            println!(
                "{:<6}  {:<28}  {:<21}  {:>7}  {:>8.2}  {:>4.0}%  {:>8.1}s",
                w.worker_id,
                w.name.chars().take(28).collect::<String>(),
                w.address,
                w.threads,
                w.samples_per_second / 1e6,
                100.0 * w.busy,
                w.silent_seconds
            );
        }
    }
    Ok(())
}

#[derive(Args)]
pub struct ControlArgs {
    /// The job's id, or a unique prefix of it (tessera jobs lists them).
    job: String,
    #[command(flatten)]
    connect: ConnectArgs,
}

#[derive(Args)]
pub struct PriorityArgs {
    /// The job's id, or a unique prefix of it.
    job: String,
    /// The new priority: higher runs first.
    #[arg(allow_negative_numbers = true)]
    priority: i32,
    #[command(flatten)]
    connect: ConnectArgs,
}

/// Pause, resume, cancel or reprioritise a job; prints what it is now.
pub fn control(job: &str, connect: &ConnectArgs, action: JobAction, priority: i32) -> Result<()> {
    let rt = runtime()?;
    let info = rt.block_on(async {
        let mut client = connect.client().await?;
        Ok::<_, anyhow::Error>(
            client
                .control_job(ControlJobRequest {
                    job_id: job.to_string(),
                    action: action as i32,
                    priority,
                })
                .await
                .map_err(|s| call_failed("changing the job", s))?
                .into_inner(),
        )
    })?;
    let what = if info.shot_id.is_empty() || info.frame.is_some() {
        "job"
    } else {
        "shot"
    };
    crate::log::emit!(false, "job.changed", { job_id = %info.job_id, state = %info.state, priority = info.priority as i64, },
        "{what} {} ({}) is {}, priority {}", short(&info.job_id), info.name, info.state, info.priority);
    Ok(())
}

pub fn control_args(args: ControlArgs, action: JobAction) -> Result<()> {
    control(&args.job, &args.connect, action, 0)
}

pub fn priority(args: PriorityArgs) -> Result<()> {
    control(&args.job, &args.connect, JobAction::Priority, args.priority)
}

#[derive(Args)]
pub struct FetchArgs {
    /// The job's or the shot's id, or a unique prefix of it.
    job: String,
    /// Where the EXR goes; a shot's frames: `NAME.####.exr`, `#` standing for the frame.
    #[arg(short, long)]
    output: PathBuf,
    /// A shot's frames to fetch (default: every frame with a sample), finished or not: e.g.
    /// 1-48, or 1-10,20.
    #[arg(long, value_parser = crate::frames::frame_list)]
    frames: Option<crate::frames::FrameList>,
    /// Replace an existing file that is not an image tessera wrote.
    #[arg(long)]
    overwrite: bool,
    #[command(flatten)]
    connect: ConnectArgs,
}

pub fn fetch(args: FetchArgs) -> Result<()> {
    let rt = runtime()?;
    rt.block_on(async {
        let mut client = args.connect.client().await?;
        let listed = list(&mut client).await?;
        let mut shots: Vec<&str> = listed
            .jobs
            .iter()
            .map(|j| j.shot_id.as_str())
            .filter(|s| !s.is_empty() && s.starts_with(args.job.as_str()))
            .collect();
        shots.dedup();
        let [shot] = shots[..] else {
            if shots.len() > 1 {
                bail!("{:?} names {} shots: give more of the id", args.job, shots.len());
            }
            if args.frames.is_some() {
                bail!("--frames: {} is not a shot (tessera jobs lists them)", args.job);
            }
            check_output(&args.output, args.overwrite)?;
            return fetch_to(&mut client, &args.job, &args.output).await;
        };
        let mut frames: Vec<&JobInfo> = listed.jobs.iter().filter(|j| j.shot_id == shot).collect();
        frames.sort_by_key(|f| f.frame);
        let wanted: Vec<&JobInfo> = match &args.frames {
            Some(list) => {
                if let Some(n) = list.0.iter().find(|n| !frames.iter().any(|f| f.frame == Some(**n))) {
                    bail!("shot {} has no frame {n}", short(shot));
                }
                frames.into_iter().filter(|f| f.frame.is_some_and(|n| list.0.contains(&n))).collect()
            }
            None => frames.into_iter().filter(|f| f.samples_done > 0).collect(),
        };
        let numbers: Vec<u32> = wanted.iter().filter_map(|f| f.frame).collect();
        let outputs = crate::frames::frame_outputs(Some(&args.output), "NAME", &numbers)?;
        for (_, path) in &outputs {
            check_output(path, args.overwrite)?;
        }
        for ((frame, path), f) in outputs.iter().zip(&wanted) {
            if f.samples_done == 0 {
                crate::log::emit!(true, "image.skipped", { job_id = %f.job_id, frame = *frame as u64, },
                    "frame {frame} has no sample yet: no image");
                continue;
            }
            fetch_to(&mut client, &f.job_id, path).await?;
        }
        Ok(())
    })
}

#[derive(Args)]
pub struct PurgeArgs {
    /// Jobs that ended (done or cancelled) at least this long ago go: 7d, 12h, 90m, 600s, 0s.
    #[arg(long, default_value = "7d", value_parser = crate::args::parse_age)]
    older_than: Duration,
    /// A state folder no service serves, purged on disk; without it, the service at
    /// --coordinator purges its own.
    #[arg(long)]
    state: Option<PathBuf>,
    #[command(flatten)]
    connect: ConnectArgs,
}

pub fn purge(args: PurgeArgs) -> Result<()> {
    let ids = match &args.state {
        Some(store) => tessera_coordinator::purge_store(store, args.older_than)?,
        None => {
            let rt = runtime()?;
            rt.block_on(async {
                let mut client = args.connect.client().await?;
                Ok::<_, anyhow::Error>(
                    client
                        .purge_jobs(tessera_proto::PurgeJobsRequest {
                            older_than_seconds: args.older_than.as_secs(),
                        })
                        .await
                        .map_err(|s| call_failed("purging jobs", s))?
                        .into_inner()
                        .job_ids,
                )
            })?
        }
    };
    for id in &ids {
        crate::log::emit!(false, "job.purged", { job_id = %id, },
            "job {} purged: its record and image are removed", short(id));
    }
    crate::log::emit!(false, "purge.done", { purged = ids.len() as u64, },
        "{} job(s) purged", ids.len());
    Ok(())
}
