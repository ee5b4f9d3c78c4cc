//! Rendering sample ranges of tiles: the unit of work a worker is given. Pure functions of the
//! scene, the settings, the tile and the sample range, so a range can be rendered anywhere, on
//! any number of threads, and gives the same bits.

use std::ops::Range;

use glam::Vec3A;
use rayon::prelude::*;
use tessera_job::{Film, PathStats, PixelSum, RenderSettings, Tile, plan_tiles};

use crate::integrator;
use crate::light::LightSamplers;
use crate::sampler::Sampler;
use crate::scene::Scene;

/// An estimator of the radiance along a camera ray: [`integrator::radiance`], or the
/// reference [`integrator::simple::radiance`].
pub trait Estimator:
    Fn(&Scene, &LightSamplers, &RenderSettings, Vec3A, Vec3A, &mut Sampler, &mut PathStats) -> Vec3A
    + Sync
{
}

impl<F> Estimator for F where
    F: Fn(
            &Scene,
            &LightSamplers,
            &RenderSettings,
            Vec3A,
            Vec3A,
            &mut Sampler,
            &mut PathStats,
        ) -> Vec3A
        + Sync
{
}

/// The per-pixel sums of samples `samples` (sample indices) of every pixel of `tile`, row-major,
/// by the production estimator.
pub fn render_tile(
    scene: &Scene,
    lights: &LightSamplers,
    settings: &RenderSettings,
    tile: &Tile,
    samples: Range<u32>,
    stats: &mut PathStats,
) -> Vec<PixelSum> {
    render_tile_with(
        &integrator::radiance,
        scene,
        lights,
        settings,
        tile,
        samples,
        stats,
    )
}

/// [`render_tile`] with the estimator `radiance`.
pub fn render_tile_with(
    radiance: &impl Estimator,
    scene: &Scene,
    lights: &LightSamplers,
    settings: &RenderSettings,
    tile: &Tile,
    samples: Range<u32>,
    stats: &mut PathStats,
) -> Vec<PixelSum> {
    let mut sums = vec![PixelSum::default(); tile.pixel_count()];
    let eye = scene.camera.eye();
    for ty in 0..tile.height {
        for tx in 0..tile.width {
            let (x, y) = (tile.x + tx, tile.y + ty);
            let pixel = y as u64 * scene.width as u64 + x as u64;
            let sum = &mut sums[(ty * tile.width + tx) as usize];
            for index in samples.clone() {
                let mut sampler = Sampler::new(settings.sampler, settings.seed, pixel, index);
                // A uniform position inside the pixel: the box filter.
                let (u, v) = sampler.get_2d();
                let dir = scene.camera.direction(x as f32 + u, y as f32 + v);
                let before = stats.segments;
                let l = radiance(scene, lights, settings, eye, dir, &mut sampler, stats);
                stats.record_path(stats.segments - before);
                if l.is_finite() && l.min_element() >= 0.0 {
                    sum.add_sample(l);
                } else {
                    stats.non_finite += 1;
                    sum.add_sample(Vec3A::ZERO);
                }
            }
        }
    }
    sums
}

/// Render samples `samples` of every pixel on the current rayon pool, tile by tile.
/// `progress` is called with the number of samples each finished tile added.
pub fn render_film(
    scene: &Scene,
    settings: &RenderSettings,
    samples: Range<u32>,
    tile_size: u32,
    progress: &(dyn Fn(u64) + Sync),
) -> (Film, PathStats) {
    render_film_with(
        &integrator::radiance,
        scene,
        settings,
        samples,
        tile_size,
        progress,
    )
}

/// [`render_film`] with the estimator `radiance`.
pub fn render_film_with(
    radiance: &impl Estimator,
    scene: &Scene,
    settings: &RenderSettings,
    samples: Range<u32>,
    tile_size: u32,
    progress: &(dyn Fn(u64) + Sync),
) -> (Film, PathStats) {
    let lights = LightSamplers::new(settings.light_sampler, &scene.emitters);
    let tiles = plan_tiles(scene.width, scene.height, tile_size);
    let per_sample = samples.len() as u64;
    let results: Vec<(Vec<PixelSum>, PathStats)> = tiles
        .par_iter()
        .map(|tile| {
            let mut stats = PathStats::default();
            let sums = render_tile_with(
                radiance,
                scene,
                &lights,
                settings,
                tile,
                samples.clone(),
                &mut stats,
            );
            progress(tile.pixel_count() as u64 * per_sample);
            (sums, stats)
        })
        .collect();
    let mut film = Film::new(scene.width, scene.height);
    let mut stats = PathStats::default();
    for (tile, (sums, s)) in tiles.iter().zip(&results) {
        film.add_tile(tile, sums);
        stats.add(s);
    }
    (film, stats)
}

/// Which pixels see an emitter directly: any of a 4×4 grid of camera rays through the pixel
/// first hits an emitter's front. Their pixels dominate the error; reports leave them out too.
pub fn directly_visible_emitter_mask(scene: &Scene) -> Vec<bool> {
    let eye = scene.camera.eye();
    (0..scene.pixel_count())
        .into_par_iter()
        .map(|i| {
            let (x, y) = (
                (i % scene.width as u64) as f32,
                (i / scene.width as u64) as f32,
            );
            (0..16).any(|k| {
                let (u, v) = ((k % 4) as f32 * 0.25 + 0.125, (k / 4) as f32 * 0.25 + 0.125);
                let dir = scene.camera.direction(x + u, y + v);
                scene
                    .bvh
                    .closest(eye, dir, f32::INFINITY)
                    .is_some_and(|h| scene.emitted(h.prim, -dir).max_element() > 0.0)
            })
        })
        .collect()
}
