//! `tessera bench`: speed and error figures printed for a scene (never a timed test).
//! For each sample stream: seconds, Msamples/s (a sample = one camera path), Mrays/s (closest
//! and shadow rays), mean path length (segments per path), and against a reference EXR the
//! RMSE and efficiency `1 / (MSE · seconds)`, over all pixels and with the pixels that see an
//! emitter directly left out.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};
use clap::Args;
use tessera_worker::bvh::{Bvh, BvhPreset};
use tessera_worker::render::directly_visible_emitter_mask;
use tessera_worker::{SamplerKind, exr_io};

use crate::metrics::compare;
use crate::{SettingsArgs, load_scene, render_with_progress, thread_pool};

#[derive(Args)]
pub struct BenchArgs {
    /// Scene file (TOML). Absent: the embedded Cornell box.
    scene: Option<PathBuf>,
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
}

pub fn run(args: BenchArgs) -> Result<()> {
    let mut scene = load_scene(args.scene.as_deref())?;
    let pool = thread_pool(args.threads)?;
    let mut base = args.settings.apply(scene.settings);
    if args.settings.spp.is_none() {
        base.spp = 1024;
    }
    let reference = match &args.reference {
        Some(p) => {
            let r = exr_io::read_rgb(p)?;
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
    };
    let mask = directly_visible_emitter_mask(&scene);
    println!(
        "scene {}: {}x{}, {} triangles, {} emitters, {} threads, {} light sampler, {} spp, max_depth {}",
        scene.name,
        scene.width,
        scene.height,
        scene.triangles.len(),
        scene.emitters.len(),
        pool.current_num_threads(),
        base.light_sampler.name(),
        base.spp,
        base.max_depth
            .map_or("unbounded".to_string(), |d| d.to_string()),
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
        let settings = tessera_worker::RenderSettings { sampler, ..base };
        let (film, stats, secs) = render_with_progress(&scene, &settings, &pool, true);
        let paths = stats.paths.max(1) as f64;
        let mut line = format!(
            "{:<12} {:>8.2} {:>11.3} {:>9.2} {:>9.3}",
            sampler.name(),
            secs,
            stats.paths as f64 / secs / 1e6,
            stats.rays as f64 / secs / 1e6,
            stats.segments as f64 / paths,
        );
        if let Some(r) = &reference {
            let means = film.means();
            let all = compare(&means, &r.rgb, None);
            let nolight = compare(&means, &r.rgb, Some(&mask));
            line += &format!(
                " {:>10.5} {:>10.0} {:>12.5} {:>12.0}",
                all.rmse(),
                all.efficiency(secs),
                nolight.rmse(),
                nolight.efficiency(secs)
            );
        }
        println!("{line}");
        if stats.non_finite > 0 {
            println!("  warning: {} non-finite samples", stats.non_finite);
        }
    }
    if args.bvh_presets {
        println!("{:<8} {:>10} {:>9}", "bvh", "build_ms", "Mrays/s");
        let settings = tessera_worker::RenderSettings { spp: 16, ..base };
        for (name, preset) in [
            ("fast", BvhPreset::Fast),
            ("medium", BvhPreset::Medium),
            ("slow", BvhPreset::Slow),
        ] {
            let start = Instant::now();
            scene.bvh = Bvh::build(&scene.triangles, preset);
            let build = start.elapsed().as_secs_f64() * 1e3;
            let (_, stats, secs) = render_with_progress(&scene, &settings, &pool, false);
            println!(
                "{:<8} {:>10.1} {:>9.2}",
                name,
                build,
                stats.rays as f64 / secs / 1e6
            );
        }
    }
    Ok(())
}
