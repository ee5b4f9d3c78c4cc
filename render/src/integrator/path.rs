//! The path: emission on the camera ray's first hit; at every vertex `L_direct` and a
//! continuation sampled from the BSDF that counts only reflected light, until Russian roulette
//! ends it.

use glam::Vec3A;
use tessera_job::{PathStats, RenderSettings};

use super::direct::{SurfacePoint, estimate_direct};
use super::roulette::{RR_START_DEPTH, russian_roulette};
use super::visibility::{BvhVisibility, Visibility};
use crate::geometry::offset_ray_origin;
use crate::light::LightSamplers;
use crate::sampler::Sampler;
use crate::scene::Scene;

/// The random numbers one path vertex uses, drawn in this order whatever the path hits, so a
/// sample's stream layout never depends on its path.
#[derive(Clone, Copy, Debug)]
struct VertexSamples {
    /// Which emitter (1D).
    light: f32,
    /// The point on it (2D).
    point: (f32, f32),
    /// The BSDF's continuation direction (2D).
    bsdf: (f32, f32),
    /// Russian roulette (1D).
    roulette: f32,
}

impl VertexSamples {
    #[inline]
    fn draw(sampler: &mut Sampler) -> VertexSamples {
        let light = sampler.get_1d();
        let point = sampler.get_2d();
        let bsdf = sampler.get_2d();
        let roulette = sampler.get_1d();
        VertexSamples {
            light,
            point,
            bsdf,
            roulette,
        }
    }
}

/// A path being traced: the radiance gathered so far, the throughput, the next ray.
#[derive(Clone, Copy, Debug)]
struct PathState {
    /// Radiance estimate so far.
    l: Vec3A,
    /// Path throughput β: the product of the continuation weights `f_r |cosθ| / pdf` (and the
    /// roulette's `1 / P`).
    beta: Vec3A,
    /// Path segments traced so far that hit a surface (the camera ray is the first).
    depth: u32,
    origin: Vec3A,
    /// Unit direction of the next segment.
    dir: Vec3A,
}

/// One sample of the radiance arriving at the camera along the ray (`origin`, unit `dir`).
pub fn radiance(
    scene: &Scene,
    lights: &LightSamplers,
    settings: &RenderSettings,
    origin: Vec3A,
    dir: Vec3A,
    sampler: &mut Sampler,
    stats: &mut PathStats,
) -> Vec3A {
    radiance_with(
        &BvhVisibility,
        scene,
        lights,
        settings,
        origin,
        dir,
        sampler,
        stats,
    )
}

/// [`radiance`] with the shadow rays' test `visibility`.
#[allow(clippy::too_many_arguments)]
pub fn radiance_with(
    visibility: &impl Visibility,
    scene: &Scene,
    lights: &LightSamplers,
    settings: &RenderSettings,
    origin: Vec3A,
    dir: Vec3A,
    sampler: &mut Sampler,
    stats: &mut PathStats,
) -> Vec3A {
    let max_depth = settings.max_depth.unwrap_or(u32::MAX);
    let mut path = PathState {
        l: Vec3A::ZERO,
        beta: Vec3A::ONE,
        depth: 0,
        origin,
        dir,
    };
    loop {
        let u = VertexSamples::draw(sampler);

        // Find the next vertex.
        stats.rays += 1;
        let Some(hit) = scene.bvh.closest(path.origin, path.dir, f32::INFINITY) else {
            break;
        };
        path.depth += 1;
        stats.segments += 1;
        let wo = -path.dir;

        // Emission counts on the camera ray only; later vertices' emission is in L_direct.
        if path.depth == 1 {
            path.l += path.beta * scene.emitted(hit.prim, wo);
        }
        if path.depth >= max_depth {
            break;
        }
        let bsdf = &scene.material(hit.prim).bsdf;
        if bsdf.is_black() {
            break;
        }
        let sp = SurfacePoint::at(scene, hit.prim, hit.b, wo);
        let wo_local = sp.frame.to_local(wo);

        // Sample one emitter for direct lighting.
        path.l += path.beta
            * estimate_direct(
                visibility, scene, lights, &sp, bsdf, wo_local, u.light, u.point, stats,
            );
        if path.depth + 1 >= max_depth {
            break;
        }

        // Sample the BSDF for the continuation: β *= f_r |cosθ| / pdf.
        let Some(bs) = bsdf.sample(wo_local, u.bsdf) else {
            break;
        };
        path.beta *= bs.weight;

        // Possibly terminate the path with Russian roulette.
        if path.depth >= RR_START_DEPTH {
            let Some(survive) = russian_roulette(path.beta, u.roulette) else {
                break;
            };
            path.beta /= survive;
        }
        path.dir = sp.frame.to_world(bs.wi).normalize();
        path.origin = offset_ray_origin(sp.p, sp.p_error, sp.n, path.dir);
    }
    path.l
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrator::simple;
    use crate::render::{render_tile, render_tile_with};
    use tessera_job::{LightSamplerKind, SamplerKind, Tile};

    fn cornell() -> Scene {
        Scene::load(&tessera_scene::bundle::embedded_default()).unwrap()
    }

    /// Every light sampler, both samplers, bounded and unbounded paths.
    fn variants() -> Vec<RenderSettings> {
        let mut out = Vec::new();
        for &light_sampler in LightSamplerKind::ALL {
            for &sampler in SamplerKind::ALL {
                for max_depth in [None, Some(3)] {
                    out.push(RenderSettings {
                        spp: 4,
                        seed: 11,
                        light_sampler,
                        sampler,
                        max_depth,
                    });
                }
            }
        }
        out
    }

    const TILE: Tile = Tile {
        x: 96,
        y: 100,
        width: 24,
        height: 20,
    };

    #[test]
    fn the_path_integrator_gives_the_reference_bits_on_lambertian_scenes() {
        let scene = cornell();
        assert!(simple::supports(&scene));
        for s in variants() {
            let lights = LightSamplers::new(s.light_sampler, &scene.emitters);
            let (mut a, mut b) = (PathStats::default(), PathStats::default());
            let path = render_tile(&scene, &lights, &s, &TILE, 0..4, &mut a);
            let reference =
                render_tile_with(&simple::radiance, &scene, &lights, &s, &TILE, 0..4, &mut b);
            assert_eq!(path, reference, "{s:?}");
            assert_eq!(a, b, "{s:?}: the same rays and segments");
        }
    }

    /// The bits the estimator renders for a small job, per [`tessera_job::ESTIMATOR_VERSION`].
    /// If this fails, the estimator's output changed: bump `ESTIMATOR_VERSION` (so journals and
    /// workers of the old one are refused) and put the new version and digest here.
    #[test]
    fn the_estimator_version_pins_the_bits() {
        use sha2::{Digest, Sha256};
        let scene = cornell();
        let mut h = Sha256::new();
        for s in variants() {
            let lights = LightSamplers::new(s.light_sampler, &scene.emitters);
            let sums = render_tile(&scene, &lights, &s, &TILE, 0..4, &mut PathStats::default());
            h.update(tessera_job::sums::encode_sums(&sums));
        }
        let digest: String = h.finalize()[..8]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(
            (tessera_job::ESTIMATOR_VERSION, digest.as_str()),
            (1, "22decdf10ac6cb9c"),
            "the estimator's output changed: bump ESTIMATOR_VERSION and pin the new digest"
        );
    }
}
