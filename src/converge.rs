//! `tessera converge`: speed against error. For each estimator variant, renders the scene at a
//! doubling series of spp (1, 2, 4, …) through the farm path (`tessera render`'s embedded
//! coordinator and worker) until the variant's time budget is spent, and measures each image
//! against a reference: RMSE, relMSE, mean bias with its standard error, efficiency
//! `1 / (MSE · seconds)` — over all pixels and with the directly visible emitters masked out.
//! Writes `DIR/converge.csv` and `DIR/converge.png` (log–log RMSE against seconds, a curve per
//! variant) and prints the table.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::Args;
use tessera_job::exr::{self, RgbImage};
use tessera_job::{Bundle, EnvironmentSampling, LightSamplerKind, RenderSettings, SamplerKind};
use tessera_render::Scene;
use tessera_render::render::directly_visible_emitter_mask;

use crate::args::SettingsArgs;
use crate::farm::{PlanArgs, StateArgs, render_embedded};
use crate::metrics::compare;

#[derive(Args)]
pub struct ConvergeArgs {
    /// Scene file (TOML, or Mitsuba 3 XML). Absent: the embedded Cornell box.
    scene: Option<PathBuf>,
    #[command(flatten)]
    defines: crate::args::DefineArgs,
    /// Reference EXR of the same scene (an independent renderer's, ideally).
    #[arg(long, conflicts_with = "reference_spp")]
    reference: Option<PathBuf>,
    /// Without --reference: render our own reference at this spp (errors then show variance,
    /// not bias).
    #[arg(long)]
    reference_spp: Option<u32>,
    /// Time budget of each variant, seconds.
    #[arg(long, default_value_t = 30.0)]
    budget_secs: f64,
    /// Variants, comma-separated, each LIGHT/SAMPLER/DEPTH[/MIS][/ENV]: LIGHT
    /// uniform|power|spatial, SAMPLER sobol|independent, DEPTH rr (unbounded, Russian roulette)
    /// or a fixed max_depth, MIS mis (the default) or nomis (the seed's estimator), ENV envis
    /// (environment map sampled by its radiance, the default) or envuniform (over the sphere).
    #[arg(
        long,
        default_value = "power/sobol/rr,power/sobol/rr/nomis,power/independent/rr,uniform/sobol/rr,spatial/sobol/rr,power/sobol/8"
    )]
    variants: String,
    /// Output folder.
    #[arg(short, long, default_value = "converge")]
    output: PathBuf,
    /// Render threads. Default: all cores.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    threads: Option<u32>,
    /// Seed of every render.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Clone, Debug)]
/// A named choice of settings (the command line's override form: what it sets overrides the
/// scene's settings).
struct Variant {
    name: String,
    settings: SettingsArgs,
}

fn parse_variants(list: &str) -> Result<Vec<Variant>> {
    list.split(',')
        .map(|v| {
            let parts: Vec<&str> = v.trim().split('/').collect();
            let [l, s, d, ref options @ ..] = parts[..] else {
                bail!(
                    "variant {v:?}: expected LIGHT/SAMPLER/DEPTH[/mis|/nomis][/envis|/envuniform], e.g. power/sobol/rr"
                );
            };
            let (mut mis, mut environment_sampling) = (None, None);
            for &o in options {
                match o {
                    "mis" | "nomis" if mis.is_none() => mis = Some(o == "mis"),
                    "envis" | "envuniform" if environment_sampling.is_none() => {
                        environment_sampling = Some(if o == "envis" {
                            EnvironmentSampling::Importance
                        } else {
                            EnvironmentSampling::Uniform
                        })
                    }
                    _ => bail!(
                        "variant {v:?}: after the depth come mis or nomis, and envis or envuniform, each at most once; not {o:?}"
                    ),
                }
            }
            let light_sampler = l
                .parse::<LightSamplerKind>()
                .map_err(|e| anyhow::anyhow!("variant {v:?}: {e}"))?;
            let sampler = s
                .parse::<SamplerKind>()
                .map_err(|e| anyhow::anyhow!("variant {v:?}: {e}"))?;
            let max_depth = match d {
                "rr" => None,
                n => Some(
                    n.parse::<u32>()
                        .ok()
                        .filter(|n| *n >= 1)
                        .with_context(|| format!("variant {v:?}: depth must be rr or ≥ 1"))?,
                ),
            };
            Ok(Variant {
                name: v.trim().to_string(),
                settings: SettingsArgs {
                    light_sampler: Some(light_sampler),
                    sampler: Some(sampler),
                    max_depth,
                    mis: Some(mis.unwrap_or(true)),
                    environment_sampling,
                    ..SettingsArgs::default()
                },
            })
        })
        .collect()
}

/// One measured render.
#[derive(Clone, Debug)]
struct Row {
    variant: String,
    spp: u32,
    seconds: f64,
    msamples: f64,
    all: Figures,
    nolight: Figures,
}

#[derive(Clone, Copy, Debug)]
struct Figures {
    rmse: f64,
    rel_mse: f64,
    bias: f64,
    bias_se: f64,
    efficiency: f64,
}

fn figures(
    image: &RgbImage,
    reference: &RgbImage,
    exclude: Option<&[bool]>,
    seconds: f64,
) -> Figures {
    let e = compare(&image.rgb, &reference.rgb, exclude);
    // Standard error of the mean over the pixels kept and channels: √(Σ var) / count.
    let var: f64 = image
        .variance
        .as_ref()
        .map(|v| {
            v.iter()
                .enumerate()
                .filter(|(i, _)| !exclude.is_some_and(|m| m[*i]))
                .map(|(_, p)| p.iter().map(|x| *x as f64).sum::<f64>())
                .sum()
        })
        .unwrap_or(0.0);
    let count = (3 * e.pixels.max(1)) as f64;
    Figures {
        rmse: e.rmse(),
        rel_mse: e.rel_mse,
        bias: e.bias,
        bias_se: var.sqrt() / count,
        efficiency: e.efficiency(seconds),
    }
}

fn render_once(
    args: &ConvergeArgs,
    bundle: &tessera_job::Bundle,
    scene: &Arc<tessera_render::Scene>,
    settings: RenderSettings,
    out: &Path,
) -> Result<(f64, RgbImage)> {
    let threads = args.threads.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |n| n as usize,
    );
    let plan = PlanArgs {
        tile: tessera_job::DEFAULT_TILE,
        batch_spp: tessera_job::DEFAULT_BATCH_SPP,
    };
    let state = StateArgs {
        state: None,
        fresh: false,
        checkpoint_secs: 0,
        no_journal: true,
        keep_journal: false,
        // Each variant's run renders over the last one's image.
        overwrite: true,
    };
    let summary = render_embedded(
        bundle.clone(),
        scene.clone(),
        settings,
        &plan,
        &state,
        (out.to_path_buf(), None),
        threads,
        false,
        None,
    )?;
    if !summary.complete {
        bail!("interrupted");
    }
    Ok((summary.seconds, exr::read_rgb(out)?))
}

pub fn run(args: ConvergeArgs) -> Result<()> {
    let variants = parse_variants(&args.variants)?;
    let (bundle, scene) =
        crate::local::load_bundle_and_scene(args.scene.as_deref(), &args.defines.define)?;
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("cannot create {}", args.output.display()))?;
    let scene = Arc::new(scene);
    let base = RenderSettings {
        seed: args.seed,
        ..scene.settings
    };
    let scratch = args.output.join(".render.exr");
    let (reference, reference_note) = reference(&args, &bundle, &scene, base)?;
    if (reference.width, reference.height) != (scene.width as usize, scene.height as usize) {
        bail!(
            "the reference is {}x{}, the scene {}x{}",
            reference.width,
            reference.height,
            scene.width,
            scene.height
        );
    }
    let mask = directly_visible_emitter_mask(&scene);
    println!(
        "converge {}: {}x{}, {} emitters, budget {:.0} s a variant; {reference_note}; {} pixels see an emitter directly (left out of the *_nolight figures)",
        scene.name,
        scene.width,
        scene.height,
        scene.emitters.len(),
        args.budget_secs,
        mask.iter().filter(|m| **m).count()
    );
    println!(
        "{:<24} {:>6} {:>8} {:>8} {:>9} {:>9} {:>10} {:>9} {:>10} {:>9} {:>10}",
        "variant",
        "spp",
        "seconds",
        "Ms/s",
        "RMSE",
        "relMSE",
        "bias",
        "bias_se",
        "eff",
        "RMSE_nl",
        "eff_nl"
    );
    let rows = sweep(
        &args,
        &variants,
        (&bundle, &scene),
        base,
        (&reference, &mask),
        &scratch,
    )?;
    let _ = std::fs::remove_file(&scratch);
    let csv = args.output.join("converge.csv");
    let text = csv_text(&rows);
    exr::write_atomically(&csv, |w| std::io::Write::write_all(w, text.as_bytes()))?;
    let png = args.output.join("converge.png");
    crate::plot::rmse_against_seconds(
        &png,
        &format!("{}: RMSE against render time", scene.name),
        &series(&rows),
    )?;
    println!("wrote {} and {}", csv.display(), png.display());
    Ok(())
}

/// The reference image and a note on what it is: the file given, or our own render at
/// `--reference-spp`.
fn reference(
    args: &ConvergeArgs,
    bundle: &Bundle,
    scene: &Arc<Scene>,
    base: RenderSettings,
) -> Result<(exr::RgbImage, String)> {
    Ok(match (&args.reference, args.reference_spp) {
        (Some(p), _) => (exr::read_rgb(p)?, format!("reference {}", p.display())),
        (None, Some(spp)) => {
            tracing::info!(
                event = "reference",
                spp,
                "rendering our own reference at {spp} spp (power/sobol/rr)"
            );
            let s = RenderSettings {
                spp,
                seed: base.seed ^ 0x5eed,
                light_sampler: LightSamplerKind::Power,
                sampler: SamplerKind::Sobol,
                max_depth: None,
                mis: true,
                environment_sampling: Default::default(),
            };
            let path = args.output.join("reference.exr");
            render_once(args, bundle, scene, s, &path)?;
            (
                exr::read_rgb(&path)?,
                format!(
                    "reference: our own {spp}-spp render ({}): the errors show variance, not bias",
                    path.display()
                ),
            )
        }
        (None, None) => bail!("give --reference REF.exr, or --reference-spp N to render our own"),
    })
}

/// Each variant at 1, 2, 4, … spp until its time budget is spent: a row each, printed as
/// it comes.
fn sweep(
    args: &ConvergeArgs,
    variants: &[Variant],
    (bundle, scene): (&Bundle, &Arc<Scene>),
    base: RenderSettings,
    (reference, mask): (&exr::RgbImage, &[bool]),
    scratch: &std::path::Path,
) -> Result<Vec<Row>> {
    let mut rows: Vec<Row> = Vec::new();
    for v in variants {
        let mut spent = 0.0;
        let mut spp = 1u32;
        let mut last = 0.0;
        loop {
            if spent > 0.0 && (spent + 2.0 * last > args.budget_secs || spp > (1 << 20)) {
                break;
            }
            // `rr` (no depth) means unbounded, whatever the scene file says.
            let settings = v.settings.apply(RenderSettings {
                spp,
                max_depth: None,
                ..base
            });
            let (seconds, image) = render_once(args, bundle, scene, settings, scratch)?;
            let row = Row {
                variant: v.name.clone(),
                spp,
                seconds,
                msamples: scene.pixel_count() as f64 * spp as f64 / seconds / 1e6,
                all: figures(&image, reference, None, seconds),
                nolight: figures(&image, reference, Some(mask), seconds),
            };
            println!(
                "{:<24} {:>6} {:>8.3} {:>8.3} {:>9.5} {:>9.5} {:>10.2e} {:>9.1e} {:>10.0} {:>9.5} {:>10.0}",
                row.variant,
                row.spp,
                row.seconds,
                row.msamples,
                row.all.rmse,
                row.all.rel_mse,
                row.all.bias,
                row.all.bias_se,
                row.all.efficiency,
                row.nolight.rmse,
                row.nolight.efficiency
            );
            rows.push(row);
            spent += seconds;
            last = seconds;
            spp *= 2;
        }
    }
    Ok(rows)
}

/// The rows as CSV.
fn csv_text(rows: &[Row]) -> String {
    let mut text = String::from(
        "variant,spp,seconds,msamples_per_s,rmse,relmse,bias,bias_se,efficiency,rmse_nolight,relmse_nolight,bias_nolight,bias_se_nolight,efficiency_nolight\n",
    );
    for r in rows {
        let _ = writeln!(
            text,
            "{},{},{:.6},{:.6},{:.8},{:.8},{:.8e},{:.8e},{:.3},{:.8},{:.8},{:.8e},{:.8e},{:.3}",
            r.variant,
            r.spp,
            r.seconds,
            r.msamples,
            r.all.rmse,
            r.all.rel_mse,
            r.all.bias,
            r.all.bias_se,
            r.all.efficiency,
            r.nolight.rmse,
            r.nolight.rel_mse,
            r.nolight.bias,
            r.nolight.bias_se,
            r.nolight.efficiency
        );
    }
    text
}

/// Per variant: (name, [(seconds, RMSE all pixels)], [(seconds, RMSE without emitters)]).
fn series(rows: &[Row]) -> Vec<crate::plot::Series> {
    let mut out: Vec<crate::plot::Series> = Vec::new();
    for r in rows {
        if out.last().is_none_or(|s| s.name != r.variant) {
            out.push(crate::plot::Series {
                name: r.variant.clone(),
                all: Vec::new(),
                nolight: Vec::new(),
            });
        }
        let s = out.last_mut().expect("pushed");
        s.all.push((r.seconds, r.all.rmse));
        s.nolight.push((r.seconds, r.nolight.rmse));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_parse_and_bad_ones_are_named() {
        let v = parse_variants("power/sobol/rr, uniform/independent/8").unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[1].settings.max_depth, Some(8));
        assert!(
            parse_variants("power/sobol")
                .unwrap_err()
                .to_string()
                .contains("power/sobol")
        );
        assert!(
            parse_variants("best/sobol/rr")
                .unwrap_err()
                .to_string()
                .contains("best")
        );
        assert!(parse_variants("power/sobol/0").is_err());
        let v = parse_variants("power/sobol/rr/nomis,spatial/sobol/4/mis").unwrap();
        assert_eq!(
            (v[0].settings.mis, v[1].settings.mis),
            (Some(false), Some(true))
        );
        assert!(parse_variants("power/sobol/rr/maybe").is_err());
        let v = parse_variants("power/sobol/rr/envuniform,power/sobol/rr/nomis/envis").unwrap();
        assert_eq!(
            (v[0].settings.mis, v[0].settings.environment_sampling),
            (Some(true), Some(EnvironmentSampling::Uniform))
        );
        assert_eq!(
            (v[1].settings.mis, v[1].settings.environment_sampling),
            (Some(false), Some(EnvironmentSampling::Importance))
        );
        assert!(parse_variants("power/sobol/rr/mis/nomis").is_err());
        assert!(parse_variants("power/sobol/rr/envis/envuniform").is_err());
    }
}
