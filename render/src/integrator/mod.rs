//! The path-traced estimator of `L(p, o) = Le(p, o) + L_direct(p, o) + L_indirect(p, o)`
//! (ESTIMATOR.md), in pbrt-v4's `PathIntegrator` shape: emission on the camera ray's first
//! hit; at every vertex ONE emitter sample with one shadow ray ([`estimate_direct`]), a
//! continuation sampled from the BSDF that counts only reflected light, and Russian roulette.
//! [`simple`] is the plain reference it is tested against. Imports no I/O, no async.

pub mod simple;

use glam::Vec3A;
use tessera_job::{PathStats, RenderSettings};

use crate::geometry::offset_ray_origin;
use crate::light::{LightSampler, LightSamplers};
use crate::material::{Bsdf, Frame};
use crate::sampler::Sampler;
use crate::scene::Scene;

/// Path segments before Russian roulette may end a path (Mitsuba's `rr_depth` default; measured
/// best for efficiency among 3, 4, 5, 7, 10 on the Cornell box).
pub const RR_START_DEPTH: u32 = 5;
/// Bounds of the survival probability `P = clamp(max β, RR_MIN, RR_MAX)`. The upper bound is
/// close to 1 on purpose: a survivor's throughput grows by ρ/P at each bounce, so its variance
/// stays finite only while ρ²/P < 1; a bound of 0.95 (a common choice) gives scenes of albedo
/// 0.99 infinite variance. Just under 1 it still ends every path of a closed ρ = 1 scene.
pub const RR_MIN: f32 = 0.05;
pub const RR_MAX: f32 = 0.999;
/// A shadow ray stops this fraction of its length short of the emitter (pbrt-v4's value).
pub const SHADOW_EPSILON: f32 = 1e-4;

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

/// Where a path meets a surface, ready for shading.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    pub p: Vec3A,
    /// A bound on the rounding error of each coordinate of `p`.
    pub p_error: Vec3A,
    /// The unit geometric normal, turned to the side of `wo`.
    pub n: Vec3A,
    /// The shading frame (its normal on the side of `wo`).
    pub frame: Frame,
}

impl SurfacePoint {
    #[inline]
    fn at(scene: &Scene, prim: u32, b: [f32; 3], wo: Vec3A) -> SurfacePoint {
        let (p, p_error) = scene.triangle(prim).point_with_error(b, 7);
        let ng = scene.normals[prim as usize];
        let n = if ng.dot(wo) >= 0.0 { ng } else { -ng };
        SurfacePoint {
            p,
            p_error,
            n,
            frame: Frame::from_normal(n),
        }
    }
}

/// The survival probability `P` of Russian roulette at throughput `beta`, from `u` in [0, 1):
/// `Some(P)` if the path goes on (its throughput is then divided by `P`), `None` if it ends.
#[inline]
pub fn russian_roulette(beta: Vec3A, u: f32) -> Option<f32> {
    let survive = beta.max_element().clamp(RR_MIN, RR_MAX);
    (u < survive).then_some(survive)
}

/// `L_direct(p, o)` with ONE emitter sample: `Le f_r V |cosθ| cosθ_r / (|pr|² pdf(r))`, with
/// `pdf(r) = pmf(s) / A_s` per unit area. `wo` is local to `sp.frame`. Zero when the point on
/// the emitter faces away, the BSDF sends nothing toward it, or it is occluded.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn estimate_direct(
    scene: &Scene,
    lights: &LightSamplers,
    sp: &SurfacePoint,
    bsdf: &Bsdf,
    wo: Vec3A,
    u_light: f32,
    u_point: (f32, f32),
    stats: &mut PathStats,
) -> Vec3A {
    let Some(choice) = lights.sample(&scene.emitters, sp.p, sp.n, u_light) else {
        return Vec3A::ZERO;
    };
    let emitter = &scene.emitters[choice.emitter];
    let r = emitter.sample(choice.pmf, u_point);
    let to_light = r.p - sp.p;
    let dist2 = to_light.length_squared();
    if !(dist2 > 0.0) {
        return Vec3A::ZERO;
    }
    let wi = to_light / dist2.sqrt();
    let cos_theta_r = emitter.normal.dot(-wi);
    let f = bsdf.f(wo, sp.frame.to_local(wi));
    if f.is_black() || cos_theta_r <= 0.0 {
        return Vec3A::ZERO;
    }
    let cos_theta = sp.n.dot(wi).abs();
    let geometry_term = cos_theta * cos_theta_r / dist2;

    // Trace one shadow ray between the two offset endpoints.
    let from = offset_ray_origin(sp.p, sp.p_error, sp.n, wi);
    let to = offset_ray_origin(r.p, r.p_error, emitter.normal, -wi);
    let d = to - from;
    let len = d.length();
    stats.rays += 1;
    if !(len > 0.0)
        || scene
            .bvh
            .occluded(from, d / len, len * (1.0 - SHADOW_EPSILON))
    {
        return Vec3A::ZERO;
    }
    emitter.le * f.colour * (f.scale * geometry_term / r.pdf_area)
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
            * estimate_direct(scene, lights, &sp, bsdf, wo_local, u.light, u.point, stats);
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
