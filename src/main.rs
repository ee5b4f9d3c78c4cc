//! `tessera`: the command line. Thin: parse arguments, set up output, call into the crates.

mod bench;
mod console;
mod converge;
mod farm;
mod loadgen;
mod log;
mod metrics;
mod plot;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use tessera_job::DEFAULT_TILE;
use tessera_job::PathStats;
use tessera_job::settings::MAX_SPP;
use tessera_job::{Bundle, Film, LightSamplerKind, RenderSettings, SamplerKind};
use tessera_render::Scene;
use tessera_render::render::render_film;
use tessera_scene::SceneDescription;

#[derive(Parser)]
#[command(
    name = "tessera",
    version,
    about = "A distributed tile render farm: unbiased path tracing into OpenEXR"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Log lines for a person (`human`: time, level, sentence) or for a program (`json`: one
    /// object a line with the event's name and fields).
    #[arg(long, global = true, value_enum, default_value_t = log::LogFormat::Human)]
    log_format: log::LogFormat,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene on this machine to an OpenEXR file (an in-process coordinator and worker).
    Render(RenderArgs),
    /// Serve a job to workers and merge their results into an OpenEXR file.
    Coordinator(farm::CoordinatorArgs),
    /// Render batches for a coordinator.
    Worker(farm::WorkerArgs),
    /// Print speed and error figures for a scene (Mrays/s, Msamples/s, path length, efficiency).
    Bench(bench::BenchArgs),
    /// Coordinator capacity: play many workers submitting tiny batches; print results/s and CPU.
    Loadgen(loadgen::LoadgenArgs),
    /// Speed against error: RMSE, bias and efficiency of estimator variants over doubling spp.
    Converge(converge::ConvergeArgs),
}

/// Settings that change the estimate; each overrides the scene file's `[render]` value.
#[derive(Args, Clone, Debug, Default)]
pub struct SettingsArgs {
    /// Samples per pixel, 1 ..= 2^31.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SPP as i64))]
    pub spp: Option<u32>,
    /// Seed of every sample stream.
    #[arg(long)]
    pub seed: Option<u64>,
    /// How direct lighting picks its one emitter: uniform | power | spatial.
    #[arg(long, value_parser = str::parse::<LightSamplerKind>)]
    pub light_sampler: Option<LightSamplerKind>,
    /// Sample streams: sobol (Owen-scrambled, the default) | independent.
    #[arg(long, value_parser = str::parse::<SamplerKind>)]
    pub sampler: Option<SamplerKind>,
    /// Maximum path segments (1 = only directly visible emitters, 2 = direct lighting). Biased;
    /// absent = unbounded with Russian roulette.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_depth: Option<u32>,
}

impl SettingsArgs {
    pub fn apply(&self, mut s: RenderSettings) -> RenderSettings {
        if let Some(v) = self.spp {
            s.spp = v;
        }
        if let Some(v) = self.seed {
            s.seed = v;
        }
        if let Some(v) = self.light_sampler {
            s.light_sampler = v;
        }
        if let Some(v) = self.sampler {
            s.sampler = v;
        }
        if self.max_depth.is_some() {
            s.max_depth = self.max_depth;
        }
        s
    }
}

#[derive(Args)]
struct RenderArgs {
    /// Scene file (TOML). Absent: the embedded Cornell box.
    scene: Option<PathBuf>,
    /// Output EXR. Default: `<scene-stem>.exr` in the current folder.
    #[arg(short, long)]
    output: Option<PathBuf>,
    #[command(flatten)]
    settings: SettingsArgs,
    #[command(flatten)]
    plan: farm::PlanArgs,
    #[command(flatten)]
    state: farm::StateArgs,
    /// Render threads. Default: all cores.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    threads: Option<u32>,
}

/// Read a scene's bundle from a file, or the embedded default, and check it (no BVH is
/// built); print its warnings.
pub fn load_description(path: Option<&Path>) -> Result<(Bundle, SceneDescription)> {
    let bundle = match path {
        Some(p) => tessera_scene::bundle::read(p)?,
        None => tessera_scene::bundle::embedded_default(),
    };
    let description = SceneDescription::load(&bundle)?;
    for w in &description.warnings {
        log::emit!(true, "scene.warning", {}, "{w}");
    }
    Ok((bundle, description))
}

/// [`load_description`], then build the renderable scene.
pub fn load_bundle_and_scene(path: Option<&Path>) -> Result<(Bundle, Scene)> {
    let (bundle, description) = load_description(path)?;
    Ok((bundle, Scene::build(description)))
}

pub fn load_scene(path: Option<&Path>) -> Result<Scene> {
    Ok(load_bundle_and_scene(path)?.1)
}

/// A rayon pool with `threads` threads (all cores if `None`).
pub fn thread_pool(threads: Option<u32>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        b = b.num_threads(n as usize);
    }
    b.build().context("cannot start the render threads")
}

/// Render the whole film on `pool` with a progress bar on stderr (drawn only on a terminal).
pub fn render_with_progress(
    scene: &Scene,
    settings: &RenderSettings,
    pool: &rayon::ThreadPool,
    show_progress: bool,
) -> (Film, PathStats, f64) {
    let total = scene.pixel_count() * settings.spp as u64;
    let bar = if show_progress {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {human_pos}/{human_len} samples  {per_sec}  ETA {eta}",
        )
        .expect("valid template"),
    );
    let start = Instant::now();
    let (film, stats) = pool.install(|| {
        render_film(scene, settings, 0..settings.spp, DEFAULT_TILE, &|n| {
            bar.inc(n)
        })
    });
    bar.finish_and_clear();
    (film, stats, start.elapsed().as_secs_f64())
}

fn main() {
    let cli = Cli::parse();
    log::init(cli.log_format);
    let result = match cli.command {
        Command::Render(a) => farm::render(
            a.scene.as_deref(),
            &a.settings,
            &a.plan,
            &a.state,
            a.output,
            a.threads,
        ),
        Command::Coordinator(a) => farm::coordinator(a),
        Command::Worker(a) => farm::worker(a),
        Command::Bench(a) => bench::run(a),
        Command::Loadgen(a) => loadgen::run(a),
        Command::Converge(a) => converge::run(a),
    };
    if let Err(e) = result {
        tracing::error!(event = "error", "{e:#}");
        std::process::exit(1);
    }
}
