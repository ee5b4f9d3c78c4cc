//! `tessera`: the command line. Thin: parse arguments, set up output, call into the crates.

mod args;
mod bench;
mod console;
mod converge;
mod farm;
mod frames;
mod loadgen;
mod local;
mod log;
mod metrics;
mod plot;
mod queue;

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::args::SettingsArgs;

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
    /// Render batches for a coordinator (staying connected between a long-lived one's jobs).
    Worker(farm::WorkerArgs),
    /// Queue a scene on a long-lived coordinator; prints the job's id (--wait -o OUT.exr: wait
    /// and write its image).
    Submit(queue::SubmitArgs),
    /// List a long-lived coordinator's jobs and workers.
    Jobs(queue::JobsArgs),
    /// Cancel a job: it leases no more; its image keeps what was merged.
    Cancel(queue::ControlArgs),
    /// Pause a job: it leases nothing until resumed.
    Pause(queue::ControlArgs),
    /// Resume a paused job, or try a failed one again on every worker.
    Resume(queue::ControlArgs),
    /// Change a job's priority (higher runs first).
    Priority(queue::PriorityArgs),
    /// Write a job's current image (finished or not) to an EXR.
    Fetch(queue::FetchArgs),
    /// Remove jobs done or cancelled long enough ago: their records, submissions and images
    /// (through the running service, or from a state folder no service serves).
    Purge(queue::PurgeArgs),
    /// Print speed and error figures for a scene (Mrays/s, Msamples/s, path length, efficiency).
    Bench(bench::BenchArgs),
    /// Coordinator capacity: play many workers submitting tiny batches; print results/s and CPU.
    Loadgen(loadgen::LoadgenArgs),
    /// Speed against error: RMSE, bias and efficiency of estimator variants over doubling spp.
    Converge(converge::ConvergeArgs),
}

#[derive(Args)]
struct RenderArgs {
    /// Scene file (TOML, or Mitsuba 3 XML), or a numbered series of them (`shot/frame.####.toml` with --frames).
    /// Absent: the embedded Cornell box.
    scene: Option<PathBuf>,
    #[command(flatten)]
    defines: args::DefineArgs,
    /// Output EXR. Default: `<scene-stem>.exr` in the current folder; for an animation
    /// `<scene-stem>.####.exr`, `#` standing for the frame number.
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
    #[command(flatten)]
    frames: frames::FrameArgs,
}

fn main() {
    let cli = Cli::parse();
    log::init(cli.log_format);
    let result = match cli.command {
        Command::Render(a) => farm::render(
            a.scene.as_deref(),
            &a.defines.define,
            &a.settings,
            &a.plan,
            &a.state,
            a.output,
            a.threads,
            &a.frames,
        ),
        Command::Coordinator(a) => farm::coordinator(a),
        Command::Worker(a) => farm::worker(a),
        Command::Submit(a) => queue::submit(a),
        Command::Jobs(a) => queue::jobs(a),
        Command::Cancel(a) => queue::control_args(a, tessera_proto::JobAction::Cancel),
        Command::Pause(a) => queue::control_args(a, tessera_proto::JobAction::Pause),
        Command::Resume(a) => queue::control_args(a, tessera_proto::JobAction::Resume),
        Command::Priority(a) => queue::priority(a),
        Command::Fetch(a) => queue::fetch(a),
        Command::Purge(a) => queue::purge(a),
        Command::Bench(a) => bench::run(a),
        Command::Loadgen(a) => loadgen::run(a),
        Command::Converge(a) => converge::run(a),
    };
    if let Err(e) = result {
        tracing::error!(event = "error", "{e:#}");
        std::process::exit(1);
    }
}
