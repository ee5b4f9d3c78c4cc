//! Scenes and rendering inside this process, for the commands that measure (bench, converge,
//! loadgen) and those that serve a scene: load a scene (its warnings logged), a thread pool,
//! the whole film with a progress bar.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use tessera_job::{Bundle, DEFAULT_TILE, Film, PathStats, RenderSettings};
use tessera_render::Scene;
use tessera_render::render::render_film;
use tessera_scene::SceneDescription;

use crate::log::emit;

/// Read a scene's bundle from a file (with a Mitsuba scene's `-D` parameters), or the
/// embedded default, and check it (no BVH is built); print its warnings.
pub fn load_description(
    path: Option<&Path>,
    defines: &[(String, String)],
) -> Result<(Bundle, SceneDescription)> {
    let bundle = match path {
        Some(p) => tessera_scene::bundle::read_with(p, defines)?,
        None if !defines.is_empty() => {
            anyhow::bail!("-D parameters are for a Mitsuba scene file (.xml); none was given")
        }
        None => tessera_scene::bundle::embedded_default(),
    };
    let description = tessera_scene::load(&bundle)?;
    for w in &description.warnings {
        emit!(true, "scene.warning", {}, "{w}");
    }
    Ok((bundle, description))
}

/// [`load_description`], then build the renderable scene.
pub fn load_bundle_and_scene(
    path: Option<&Path>,
    defines: &[(String, String)],
) -> Result<(Bundle, Scene)> {
    let (bundle, description) = load_description(path, defines)?;
    let scene = Scene::build(description, &bundle)?;
    Ok((bundle, scene))
}

pub fn load_scene(path: Option<&Path>) -> Result<Scene> {
    Ok(load_bundle_and_scene(path, &[])?.1)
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
