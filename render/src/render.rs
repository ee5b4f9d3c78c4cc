//! Rendering sample ranges of tiles: the unit of work a worker is given. Pure functions of the
//! scene, the settings, the tile and the sample range, so a range can be rendered anywhere, on
//! any number of threads, and gives the same bits.

use std::ops::Range;

use glam::Vec3A;
use rayon::prelude::*;
use tessera_job::{Film, PathStats, PixelSum, RenderSettings, Tile, plan_tiles};

use crate::camera::Camera;
use crate::integrator;
#[cfg(any(test, feature = "testing"))]
use crate::integrator::Visibility;
use crate::light::LightSamplers;
use crate::sampler::{PixelStreams, Sampler};
use crate::scene::Scene;

/// An estimator of the radiance along a camera ray: [`integrator::radiance`], or the
/// reference `integrator::simple::radiance` (tests only).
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
/// by the production estimator, seen by the scene's still camera.
pub fn render_tile(
    scene: &Scene,
    lights: &LightSamplers,
    settings: &RenderSettings,
    tile: &Tile,
    samples: Range<u32>,
    stats: &mut PathStats,
) -> Vec<PixelSum> {
    render_tile_seen_by(&scene.camera, scene, lights, settings, tile, samples, stats)
}

/// [`render_tile`] seen by `camera` (an animation's frame: the scene is the same for every
/// frame, only the camera moves).
pub fn render_tile_seen_by(
    camera: &Camera,
    scene: &Scene,
    lights: &LightSamplers,
    settings: &RenderSettings,
    tile: &Tile,
    samples: Range<u32>,
    stats: &mut PathStats,
) -> Vec<PixelSum> {
    sums_of_tile(
        &integrator::radiance,
        camera,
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
    sums_of_tile(
        radiance,
        &scene.camera,
        scene,
        lights,
        settings,
        tile,
        samples,
        stats,
    )
}

/// The sums of `samples` of every pixel of `tile` through `camera`, by `radiance`.
#[allow(clippy::too_many_arguments)]
fn sums_of_tile(
    radiance: &impl Estimator,
    camera: &Camera,
    scene: &Scene,
    lights: &LightSamplers,
    settings: &RenderSettings,
    tile: &Tile,
    samples: Range<u32>,
    stats: &mut PathStats,
) -> Vec<PixelSum> {
    let mut sums = vec![PixelSum::default(); tile.pixel_count()];
    let eye = camera.eye();
    for ty in 0..tile.height {
        for tx in 0..tile.width {
            let (x, y) = (tile.x + tx, tile.y + ty);
            let pixel = y as u64 * scene.width as u64 + x as u64;
            let sum = &mut sums[(ty * tile.width + tx) as usize];
            let streams = PixelStreams::new(settings.sampler, settings.seed, pixel);
            for index in samples.clone() {
                let mut sampler = streams.sampler(index);
                // A position drawn from the pixel filter (the box: uniform in the pixel).
                let (u, v) = sampler.get_2d();
                let dir = camera.direction(
                    scene.filter.position(x, scene.width, u),
                    scene.filter.position(y, scene.height, v),
                );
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
    let lights = scene.light_samplers(settings);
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
    let mut film = Film::new(scene.width, scene.height, tile_size);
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

/// Sums over samples of one region of the image (see [`paired_difference`]), in the mean of
/// the three channels.
#[cfg(any(test, feature = "testing"))]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairedSums {
    pub samples: u64,
    /// Σ L estimated with the first visibility test.
    pub first: f64,
    /// Σ (L_second − L_first) and Σ (L_second − L_first)².
    pub diff: f64,
    pub diff_sq: f64,
}

#[cfg(any(test, feature = "testing"))]
impl PairedSums {
    fn add(&mut self, o: &PairedSums) {
        self.samples += o.samples;
        self.first += o.first;
        self.diff += o.diff;
        self.diff_sq += o.diff_sq;
    }

    /// The second estimate's mean relative to the first's, minus one, with its standard error
    /// (from the spread of the per-sample differences): `(relative, standard error)`.
    pub fn relative_difference(&self) -> (f64, f64) {
        let n = self.samples as f64;
        if n < 2.0 || self.first <= 0.0 {
            return (0.0, 0.0);
        }
        let mean = self.diff / n;
        let var = (self.diff_sq / n - mean * mean).max(0.0) * n / (n - 1.0);
        let m = self.first / n;
        (mean / m, (var / n).sqrt() / m)
    }
}

/// Render every sample of `scene` twice with the very same random numbers — its shadow rays
/// tested by `first`, then by `second` — and sum the difference per region: the material the
/// sample's camera ray hits first (`None`: nothing). The paths are the same (a shadow ray's
/// answer does not steer a path), so the difference is the visibility decisions alone, free of
/// sampling noise between the two. A measurement of visibility tests, not rendering: behind the
/// `testing` feature.
#[cfg(any(test, feature = "testing"))]
pub fn paired_difference(
    scene: &Scene,
    settings: &RenderSettings,
    first: &impl Visibility,
    second: &impl Visibility,
) -> std::collections::BTreeMap<Option<u32>, PairedSums> {
    use std::collections::BTreeMap;
    let lights = scene.light_samplers(settings);
    let eye = scene.camera.eye();
    let mean3 = |v: Vec3A| (v.x as f64 + v.y as f64 + v.z as f64) / 3.0;
    let rows: Vec<BTreeMap<Option<u32>, PairedSums>> = (0..scene.height)
        .into_par_iter()
        .map(|y| {
            let mut out: BTreeMap<Option<u32>, PairedSums> = BTreeMap::new();
            let mut stats = PathStats::default();
            for x in 0..scene.width {
                let pixel = y as u64 * scene.width as u64 + x as u64;
                for index in 0..settings.spp {
                    let estimate =
                        |visibility: &dyn Fn(&mut Sampler, Vec3A, &mut PathStats) -> Vec3A,
                         stats: &mut PathStats| {
                            let mut sampler =
                                Sampler::new(settings.sampler, settings.seed, pixel, index);
                            let (u, v) = sampler.get_2d();
                            let dir = scene.camera.direction(
                                scene.filter.position(x, scene.width, u),
                                scene.filter.position(y, scene.height, v),
                            );
                            (dir, visibility(&mut sampler, dir, stats))
                        };
                    let (dir, a) = estimate(
                        &|s, dir, st| {
                            integrator::radiance_with(
                                first, scene, &lights, settings, eye, dir, s, st,
                            )
                        },
                        &mut stats,
                    );
                    let (_, b) = estimate(
                        &|s, dir, st| {
                            integrator::radiance_with(
                                second, scene, &lights, settings, eye, dir, s, st,
                            )
                        },
                        &mut stats,
                    );
                    let region = scene
                        .bvh
                        .closest(eye, dir, f32::INFINITY)
                        .map(|h| scene.mesh.material_of[h.prim as usize]);
                    let (a, b) = (mean3(a), mean3(b));
                    out.entry(region).or_default().add(&PairedSums {
                        samples: 1,
                        first: a,
                        diff: b - a,
                        diff_sq: (b - a) * (b - a),
                    });
                }
            }
            out
        })
        .collect();
    let mut all: BTreeMap<Option<u32>, PairedSums> = BTreeMap::new();
    for row in rows {
        for (k, v) in row {
            all.entry(k).or_default().add(&v);
        }
    }
    all
}
