//! `tessera bench`: speed and error figures printed for a scene (never a timed test).
//! For each sample stream: seconds, Msamples/s (a sample = one camera path), Mrays/s (closest
//! and shadow rays), mean path length (segments per path), and against a reference EXR the
//! RMSE and efficiency `1 / (MSE · seconds)`, over all pixels and with the pixels that see an
//! emitter directly left out.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};
use clap::Args;
use tessera_job::{SamplerKind, exr};
use tessera_render::bvh::BvhPreset;
use tessera_render::render::directly_visible_emitter_mask;

use crate::args::SettingsArgs;
use crate::local::{render_with_progress, thread_pool};
use crate::metrics::compare;

#[derive(Args)]
pub struct BenchArgs {
    /// Scene file (TOML, or Mitsuba 3 XML). Absent: the embedded Cornell box.
    scene: Option<PathBuf>,
    #[command(flatten)]
    defines: crate::args::DefineArgs,
    /// Reference EXR of the same scene, for RMSE and efficiency.
    #[arg(long)]
    reference: Option<PathBuf>,
    #[command(flatten)]
    settings: SettingsArgs,
    /// Render threads. Default: all cores.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    threads: Option<u32>,
    /// Also compare obvhs's BVH build presets (build time, Mrays/s at 16 spp).
    #[arg(long)]
    bvh_presets: bool,
    /// Only the farm's overhead: Msamples/s of the plain in-process renderer, of `tessera
    /// render` (embedded coordinator and worker) with and without its journal, and of a
    /// coordinator with two local worker processes of one thread each, at the default tile and
    /// batch size.
    #[arg(long)]
    farm: bool,
    /// With --farm: how many rounds of all the ways to time (the median is reported).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
    rounds: u32,
}

pub fn run(args: BenchArgs) -> Result<()> {
    if args.farm {
        return farm_overhead(&args);
    }
    let before_load = peak_resident_bytes();
    let start = Instant::now();
    let (bundle, description) =
        crate::local::load_description(args.scene.as_deref(), &args.defines.define)?;
    let parsed = start.elapsed().as_secs_f64();
    // As a worker does: the OBJ text is dropped once the meshes are read.
    let mut scene = tessera_render::Scene::build_owned(description, bundle)?;
    let loaded = start.elapsed().as_secs_f64();
    let after_load = peak_resident_bytes();
    let resident = process_status_bytes("VmRSS:");
    let pool = thread_pool(args.threads)?;
    let mut base = args.settings.apply(scene.settings);
    if args.settings.spp.is_none() {
        base.spp = 1024;
    }
    let reference = reference(&args, &scene)?;
    let mask = directly_visible_emitter_mask(&scene);
    println!(
        "scene {}: {}x{}, {} triangles, {} emitters, {} threads, {} light sampler, {} spp, max_depth {}",
        scene.name,
        scene.width,
        scene.height,
        scene.triangle_count(),
        scene.emitters.len(),
        pool.current_num_threads(),
        base.light_sampler.name(),
        base.spp,
        base.max_depth
            .map_or("unbounded".to_string(), |d| d.to_string()),
    );
    println!(
        "load {loaded:.3} s (read + parse {parsed:.3} s, normals + emitters + BVH {:.3} s), peak resident {:.1} MB ({:.1} MB before loading), {:.1} MB resident once loaded",
        loaded - parsed,
        after_load as f64 / 1e6,
        before_load as f64 / 1e6,
        resident as f64 / 1e6,
    );
    if let Some(r) = &reference {
        println!(
            "reference {} ({} pixels see an emitter directly)",
            args.reference.as_ref().unwrap().display(),
            mask.iter().filter(|m| **m).count()
        );
        let _ = r;
    }
    println!(
        "{:<12} {:>8} {:>11} {:>9} {:>9} {:>10} {:>10} {:>12} {:>12}",
        "sampler",
        "seconds",
        "Msamples/s",
        "Mrays/s",
        "path_len",
        "RMSE",
        "efficiency",
        "RMSE_nolight",
        "eff_nolight"
    );
    let samplers = match args.settings.sampler {
        Some(s) => vec![s],
        None => vec![SamplerKind::Independent, SamplerKind::Sobol],
    };
    for sampler in samplers {
        let settings = tessera_job::RenderSettings { sampler, ..base };
        println!(
            "{}",
            sampler_line(&scene, &settings, &pool, reference.as_ref(), &mask)
        );
    }
    if args.bvh_presets {
        bvh_presets(&mut scene, base, &pool);
    }
    Ok(())
}

/// The reference image `--reference` names, checked against the scene's size.
fn reference(args: &BenchArgs, scene: &tessera_render::Scene) -> Result<Option<exr::RgbImage>> {
    Ok(match &args.reference {
        Some(p) => {
            let r = exr::read_rgb(p)?;
            if (r.width, r.height) != (scene.width as usize, scene.height as usize) {
                bail!(
                    "{}: the reference is {}x{}, the scene {}x{}",
                    p.display(),
                    r.width,
                    r.height,
                    scene.width,
                    scene.height
                );
            }
            Some(r)
        }
        None => None,
    })
}

/// One sampler's render: its speed, and its error against the reference if there is one.
fn sampler_line(
    scene: &tessera_render::Scene,
    settings: &tessera_job::RenderSettings,
    pool: &rayon::ThreadPool,
    reference: Option<&exr::RgbImage>,
    mask: &[bool],
) -> String {
    let sampler = settings.sampler;
    let (film, stats, secs) = render_with_progress(scene, settings, pool, true);
    let paths = stats.paths.max(1) as f64;
    let mut line = format!(
        "{:<12} {:>8.2} {:>11.3} {:>9.2} {:>9.3}",
        sampler.name(),
        secs,
        stats.paths as f64 / secs / 1e6,
        stats.rays as f64 / secs / 1e6,
        stats.segments as f64 / paths,
    );
    if let Some(r) = reference {
        let means = film.means();
        let all = compare(&means, &r.rgb, None);
        let nolight = compare(&means, &r.rgb, Some(mask));
        line += &format!(
            " {:>10.5} {:>10.0} {:>12.5} {:>12.0}",
            all.rmse(),
            all.efficiency(secs),
            nolight.rmse(),
            nolight.efficiency(secs)
        );
    }
    if stats.non_finite > 0 {
        line += &format!("\n  warning: {} non-finite samples", stats.non_finite);
    }
    line
}

/// Each BVH build preset: its build time and the rays a second it traces.
fn bvh_presets(
    scene: &mut tessera_render::Scene,
    base: tessera_job::RenderSettings,
    pool: &rayon::ThreadPool,
) {
    println!("{:<8} {:>10} {:>9}", "bvh", "build_ms", "Mrays/s");
    let settings = tessera_job::RenderSettings { spp: 16, ..base };
    for (name, preset) in [
        ("sah", BvhPreset::Sah),
        ("ploc", BvhPreset::Ploc),
        ("splits", BvhPreset::Splits),
    ] {
        let start = Instant::now();
        scene.rebuild_bvh(preset);
        let build = start.elapsed().as_secs_f64() * 1e3;
        let (_, stats, secs) = render_with_progress(scene, &settings, pool, false);
        println!(
            "{:<8} {:>10.1} {:>9.2}",
            name,
            build,
            stats.rays as f64 / secs / 1e6
        );
    }
}

/// Two summaries of the farm's overhead that a slow spell of the machine cannot bias much:
/// the median of the bracketed changes, and the best run of each way against the best of as
/// many plain runs (noise only ever adds time).
fn print_overhead(ways: &[&str], changes: &mut [Vec<f64>], best: [f64; 3], best_plain: [f64; 3]) {
    println!(
        "{:<36} {:>8} {:>14} {:>9}   bracketed changes, sorted",
        "change against the plain renderer", "median", "mean ± s.e.", "best/best"
    );
    for (((way, c), b), p) in ways
        .iter()
        .zip(changes.iter_mut())
        .zip(best)
        .zip(best_plain)
    {
        c.sort_by(f64::total_cmp);
        let list: Vec<String> = c.iter().map(|v| format!("{v:+.1}")).collect();
        let (mean, se) = mean_and_standard_error(c);
        println!(
            "  {way:<34} {:>+7.1}% {:>+7.1} ± {se:.1}% {:>+8.1}%   {} %",
            median(c),
            mean,
            (p / b - 1.0) * 100.0,
            list.join(", ")
        );
    }
}

/// The process's peak resident memory so far (`VmHWM`), in bytes; 0 where /proc does not say.
fn peak_resident_bytes() -> u64 {
    process_status_bytes("VmHWM:")
}

/// A size line (`VmHWM:`, `VmRSS:`, in kB) of /proc/self/status, in bytes; 0 where it does not say.
fn process_status_bytes(key: &str) -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// Msamples/s of the same job three ways, in one run. The machine is shared and its speed
/// drifts by several percent within seconds, so every run of a farm way sits between two runs
/// of the plain renderer and is compared with their mean; `rounds` rounds time every way once
/// each in a rotating order. Reported: each way's median change, and its best run against the
/// best of the plain runs just before its runs.
fn farm_overhead(args: &BenchArgs) -> Result<()> {
    use std::sync::Arc;

    let (bundle, scene) =
        crate::local::load_bundle_and_scene(args.scene.as_deref(), &args.defines.define)?;
    let mut settings = args.settings.apply(scene.settings);
    if args.settings.spp.is_none() {
        settings.spp = 256;
    }
    let threads = args.threads.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |n| n as usize,
    );
    let samples = scene.pixel_count() as f64 * settings.spp as f64;
    let plan = crate::farm::PlanArgs {
        tile: tessera_job::DEFAULT_TILE,
        batch_spp: tessera_job::DEFAULT_BATCH_SPP,
    };
    let dir = std::env::temp_dir().join(format!("tessera-bench-farm-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    println!(
        "farm overhead: {} {}x{}, {} spp, tile {}, {} spp a batch, {threads} threads, {} rounds",
        scene.name, scene.width, scene.height, settings.spp, plan.tile, plan.batch_spp, args.rounds
    );
    let scene = Arc::new(scene);
    let state = crate::farm::StateArgs {
        state: Some(dir.join("embedded.state")),
        fresh: true,
        checkpoint_secs: 0,
        no_journal: false,
        keep_journal: false,
        overwrite: false,
    };
    // The embedded farm with and without its journal: the journal's cost, in the same run.
    let unjournaled = crate::farm::StateArgs {
        state: None,
        fresh: false,
        no_journal: true,
        // Each round renders over the last round's image.
        overwrite: true,
        ..state.clone()
    };
    const WAYS: [&str; 3] = [
        "tessera render (embedded farm)",
        "tessera render --no-journal",
        "coordinator + 2 worker processes",
    ];
    let mut changes: [Vec<f64>; 3] = Default::default();
    let plain_run = || -> Result<f64> {
        let pool = thread_pool(Some(threads as u32))?;
        let (_, _, seconds) = render_with_progress(&scene, &settings, &pool, false);
        Ok(seconds)
    };
    let way_run = |k: usize| -> Result<f64> {
        if k == 2 {
            return farm_processes(args, &settings, threads, &dir.join("farm.exr"));
        }
        let (state, out) = [(&state, "embedded.exr"), (&unjournaled, "unjournaled.exr")][k];
        let summary = crate::farm::render_embedded(
            bundle.clone(),
            scene.clone(),
            settings,
            &plan,
            state,
            (dir.join(out), None),
            threads,
            false,
            None,
        )?;
        Ok(summary.seconds)
    };
    // Per way: its best run, and the best of the plain runs just before its runs (as many
    // plain runs as its own, so neither side has more chances of a lucky run).
    let mut best = [f64::INFINITY; 3];
    let mut best_plain = [f64::INFINITY; 3];
    let mut before = plain_run()?;
    println!(
        "{:<42} {:>7.2} s {:>7.3} Msamples/s",
        "plain in-process renderer",
        before,
        samples / before / 1e6
    );
    for round in 0..args.rounds as usize {
        // Every way once a round, in a rotating order, each between two plain runs.
        for j in 0..WAYS.len() {
            let k = (j + round) % WAYS.len();
            let seconds = way_run(k)?;
            let after = plain_run()?;
            best[k] = best[k].min(seconds);
            best_plain[k] = best_plain[k].min(before);
            let plain_rate = samples / ((before + after) / 2.0) / 1e6;
            let rate = samples / seconds / 1e6;
            let change = (rate / plain_rate - 1.0) * 100.0;
            changes[k].push(change);
            println!(
                "round {}: {:<34} {:>7.2} s {:>7.3} Msamples/s ({change:+.1} % against plain {:.2} s | {:.2} s)",
                round + 1,
                WAYS[k],
                seconds,
                rate,
                before,
                after
            );
            before = after;
        }
    }
    let farm = std::fs::read(dir.join("farm.exr"))?;
    let identical = farm == std::fs::read(dir.join("embedded.exr"))?
        && farm == std::fs::read(dir.join("unjournaled.exr"))?;
    print_overhead(&WAYS, &mut changes, best, best_plain);
    println!("farm and embedded EXRs (with and without journal) byte-identical: {identical}");
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// A coordinator process and two worker processes of `threads / 2` threads on loopback render
/// the job to `output`; returns the coordinator's own render time.
fn farm_processes(
    args: &BenchArgs,
    settings: &tessera_job::RenderSettings,
    threads: usize,
    output: &std::path::Path,
) -> Result<f64> {
    use std::process::{Command, Stdio};

    let exe = std::env::current_exe()?;
    let mut coord_args: Vec<String> = vec!["coordinator".into()];
    if let Some(p) = &args.scene {
        coord_args.push(p.display().to_string());
    }
    coord_args.extend([
        "--listen".into(),
        "127.0.0.1:0".into(),
        "--fresh".into(),
        "--checkpoint-secs".into(),
        "0".into(),
        "-o".into(),
        output.display().to_string(),
        "--spp".into(),
        settings.spp.to_string(),
        "--seed".into(),
        settings.seed.to_string(),
        "--light-sampler".into(),
        settings.light_sampler.name().into(),
        "--sampler".into(),
        settings.sampler.name().into(),
    ]);
    if let Some(d) = settings.max_depth {
        coord_args.extend(["--max-depth".into(), d.to_string()]);
    }
    let mut coordinator = Command::new(&exe)
        .args(&coord_args)
        .args(["--log-format", "json"])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()?;
    let mut events = crate::log::json_events(coordinator.stderr.take().expect("piped"));
    let Some(address) = events
        .by_ref()
        .find(|e| e["event"] == "listening")
        .and_then(|e| e["address"].as_str().map(str::to_string))
    else {
        let _ = coordinator.kill();
        let _ = coordinator.wait();
        anyhow::bail!("the coordinator did not start");
    };
    let url = format!("http://{address}");
    let mut workers = Vec::new();
    for _ in 0..2 {
        workers.push(
            Command::new(&exe)
                .args([
                    "worker",
                    "--coordinator",
                    &url,
                    "--threads",
                    &(threads / 2).max(1).to_string(),
                ])
                .stderr(Stdio::null())
                .spawn()?,
        );
    }
    // The coordinator's own render time.
    let seconds = events
        .find(|e| e["event"] == "job.finished")
        .and_then(|e| e["seconds"].as_f64());
    events.for_each(drop);
    let status = coordinator.wait()?;
    for mut w in workers {
        w.wait()?;
    }
    match seconds {
        Some(s) if status.success() => Ok(s),
        _ => anyhow::bail!("the coordinator failed ({status})"),
    }
}

/// The mean of the values and its standard error (the sample deviation over √n; 0 for one
/// value).
fn mean_and_standard_error(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, 0.0);
    }
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (variance / n).sqrt())
}

/// The median of sorted values (the mean of the middle two for an even count).
fn median(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_standard_error_of_a_few_values() {
        let (mean, se) = mean_and_standard_error(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(mean, 2.5);
        // Sample variance 5/3, over n = 4.
        assert!((se - (5.0f64 / 3.0 / 4.0).sqrt()).abs() < 1e-12);
        assert_eq!(mean_and_standard_error(&[7.0]), (7.0, 0.0));
        assert_eq!(median(&[1.0, 2.0, 3.0, 10.0]), 2.5);
    }
}
