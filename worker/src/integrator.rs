//! The path-traced estimator of `L(p, o) = Le(p, o) + L_direct(p, o) + L_indirect(p, o)`
//! (ESTIMATOR.md): emission on the camera ray's first hit, next-event estimation with ONE emitter
//! and one shadow ray at every vertex, a cosine-sampled continuation that counts only reflected
//! light, and Russian roulette. Imports no I/O, no async.

use glam::Vec3A;

use crate::geometry::offset_ray_origin;
use crate::light::LightSampler;
use crate::sampler::Sampler;
use crate::scene::{RenderSettings, Scene};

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

/// Counters a render reports (rays traced, path segments).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PathStats {
    /// Closest-hit rays plus shadow rays.
    pub rays: u64,
    /// Path segments that hit a surface (camera ray included).
    pub segments: u64,
    /// Camera paths (samples).
    pub paths: u64,
    /// Samples whose estimate was not finite and was replaced by zero: must stay 0.
    pub non_finite: u64,
    /// The longest path, in segments.
    pub max_segments: u64,
    /// Paths by length: bucket k counts paths of [2^k, 2^(k+1)) segments (bucket 0: 0 or 1).
    pub length_histogram: [u64; 16],
}

impl PathStats {
    pub fn add(&mut self, o: &PathStats) {
        self.rays += o.rays;
        self.segments += o.segments;
        self.paths += o.paths;
        self.non_finite += o.non_finite;
        self.max_segments = self.max_segments.max(o.max_segments);
        for (a, b) in self.length_histogram.iter_mut().zip(&o.length_histogram) {
            *a += b;
        }
    }

    /// Count one finished path of `segments` segments.
    pub fn record_path(&mut self, segments: u64) {
        self.paths += 1;
        self.max_segments = self.max_segments.max(segments);
        let bucket = (63 - segments.max(1).leading_zeros()) as usize;
        self.length_histogram[bucket.min(15)] += 1;
    }

    /// The histogram in words: `1: n, 2-3: n, 4-7: n, …` (empty buckets left out), and the max.
    pub fn histogram_text(&self) -> String {
        let mut parts: Vec<String> = self
            .length_histogram
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(k, n)| match k {
                0 => format!("0-1: {n}"),
                _ => format!("{}-{}: {n}", 1u64 << k, (1u64 << (k + 1)) - 1),
            })
            .collect();
        parts.push(format!("max {}", self.max_segments));
        parts.join(", ")
    }
}

/// A unit direction about `n` with density `cosθ / π` per steradian, from `u` in [0,1)²
/// (Shirley–Chiu concentric disk, lifted to the hemisphere: Malley's method).
#[inline]
pub fn sample_cosine_hemisphere(n: Vec3A, u: (f32, f32)) -> Vec3A {
    let (a, b) = (2.0 * u.0 - 1.0, 2.0 * u.1 - 1.0);
    let (r, phi) = if a == 0.0 && b == 0.0 {
        (0.0, 0.0)
    } else if a.abs() > b.abs() {
        (a, std::f32::consts::FRAC_PI_4 * (b / a))
    } else {
        (
            b,
            std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (a / b),
        )
    };
    let (x, y) = (r * phi.cos(), r * phi.sin());
    let z = (1.0 - x * x - y * y).max(0.0).sqrt();
    let (t, bt) = orthonormal_basis(n);
    (t * x + bt * y + n * z).normalize()
}

/// Two unit vectors completing `n` to an orthonormal basis (Duff et al. 2017).
#[inline]
pub fn orthonormal_basis(n: Vec3A) -> (Vec3A, Vec3A) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3A::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3A::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// `L_direct(p, o)` for a Lambertian point (`f_r = kd / π`) with ONE emitter sample:
/// `Le f_r V cosθ cosθ_r / (|pr|² pdf(r))`, `pdf(r) = pmf(s) / A_s` per unit area.
/// `p_error` bounds `p`'s rounding error; `n` faces the side being shaded. Zero when the point
/// on the emitter is behind `p`, faces away, or is occluded.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn estimate_direct(
    scene: &Scene,
    lights: &LightSampler,
    p: Vec3A,
    p_error: Vec3A,
    n: Vec3A,
    kd: Vec3A,
    u_light: f32,
    u_point: (f32, f32),
    stats: &mut PathStats,
) -> Vec3A {
    let Some(choice) = lights.sample(&scene.emitters, p, n, u_light) else {
        return Vec3A::ZERO;
    };
    let emitter = &scene.emitters[choice.emitter];
    let (r, r_error) = emitter.shape.sample_uniform(u_point);
    let to_light = r - p;
    let dist2 = to_light.length_squared();
    if !(dist2 > 0.0) {
        return Vec3A::ZERO;
    }
    let wi = to_light / dist2.sqrt();
    let cos_theta = n.dot(wi);
    let cos_theta_r = emitter.normal.dot(-wi);
    if cos_theta <= 0.0 || cos_theta_r <= 0.0 {
        return Vec3A::ZERO;
    }
    let pdf_light = choice.pmf / emitter.area;
    let geometry_term = cos_theta * cos_theta_r / dist2;

    // Trace one shadow ray between the two offset endpoints.
    let from = offset_ray_origin(p, p_error, n, wi);
    let to = offset_ray_origin(r, r_error, emitter.normal, -wi);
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
    emitter.le * kd * (std::f32::consts::FRAC_1_PI * geometry_term / pdf_light)
}

/// One sample of the radiance arriving at the camera along the ray (`origin`, unit `dir`).
/// Each vertex draws, in this order whatever it hits: the emitter choice (1D), the point on the
/// emitter (2D), the continuation direction (2D), the roulette number (1D).
pub fn radiance(
    scene: &Scene,
    lights: &LightSampler,
    settings: &RenderSettings,
    mut origin: Vec3A,
    mut dir: Vec3A,
    sampler: &mut Sampler,
    stats: &mut PathStats,
) -> Vec3A {
    let max_depth = settings.max_depth.unwrap_or(u32::MAX);
    let mut l = Vec3A::ZERO;
    let mut beta = Vec3A::ONE;
    let mut depth = 0u32;
    loop {
        let u_light = sampler.get_1d();
        let u_point = sampler.get_2d();
        let u_dir = sampler.get_2d();
        let u_rr = sampler.get_1d();

        // Find the next vertex.
        stats.rays += 1;
        let Some(hit) = scene.bvh.closest(origin, dir, f32::INFINITY) else {
            break;
        };
        depth += 1;
        stats.segments += 1;
        let wo = -dir;

        // Emission counts on the camera ray only; later vertices' emission is in L_direct.
        if depth == 1 {
            l += beta * scene.emitted(hit.prim, wo);
        }
        if depth >= max_depth {
            break;
        }
        let material = scene.material(hit.prim);
        if material.kd.max_element() <= 0.0 {
            break;
        }
        let (p, p_error) = scene.triangles[hit.prim as usize].point_with_error(hit.b, 7);
        let ng = scene.normals[hit.prim as usize];
        let n = if ng.dot(wo) >= 0.0 { ng } else { -ng };

        // Sample one emitter for direct lighting.
        l += beta
            * estimate_direct(
                scene,
                lights,
                p,
                p_error,
                n,
                material.kd,
                u_light,
                u_point,
                stats,
            );
        if depth + 1 >= max_depth {
            break;
        }

        // Continue with a cosine-sampled direction: f_r cosθ / pdf(ω) = kd.
        beta *= material.kd;

        // Possibly terminate the path with Russian roulette.
        if depth >= RR_START_DEPTH {
            let survive = beta.max_element().clamp(RR_MIN, RR_MAX);
            if u_rr >= survive {
                break;
            }
            beta /= survive;
        }
        dir = sample_cosine_hemisphere(n, u_dir);
        origin = offset_ray_origin(p, p_error, n, dir);
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_samples_have_the_cosine_density() {
        // E[cosθ] under pdf cosθ/π is 2/3; the directions stay in the hemisphere.
        let n = Vec3A::new(0.3, -0.5, 0.8).normalize();
        let m = 256;
        let mut sum = 0.0f64;
        for i in 0..m {
            for j in 0..m {
                let w = sample_cosine_hemisphere(
                    n,
                    ((i as f32 + 0.5) / m as f32, (j as f32 + 0.5) / m as f32),
                );
                assert!((w.length() - 1.0).abs() < 1e-5);
                let c = w.dot(n);
                assert!(c >= -1e-6);
                sum += c as f64;
            }
        }
        let mean = sum / (m * m) as f64;
        assert!((mean - 2.0 / 3.0).abs() < 1e-3, "{mean}");
    }

    #[test]
    fn basis_is_orthonormal() {
        for n in [
            Vec3A::Z,
            -Vec3A::Z,
            Vec3A::X,
            Vec3A::new(0.2, 0.9, -0.3).normalize(),
        ] {
            let (t, b) = orthonormal_basis(n);
            assert!(t.dot(n).abs() < 1e-6 && b.dot(n).abs() < 1e-6 && t.dot(b).abs() < 1e-6);
            assert!((t.length() - 1.0).abs() < 1e-6 && (b.length() - 1.0).abs() < 1e-6);
        }
    }
}
