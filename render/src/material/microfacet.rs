//! The GGX (Trowbridge–Reitz) microfacet distribution, isotropic, with the separable Smith
//! masking term and sampling of the visible normals (Heitz 2018) — the model of Mitsuba 3's
//! `roughconductor` with `distribution = ggx` and `sample_visible = true`. Directions are local
//! (z along the normal).

use glam::Vec3A;
use tessera_scene::unfused::cross;

/// `D(wm)`: the density of microfacet normals, per unit projected area.
#[inline]
pub fn d(wm: Vec3A, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    let c2 = wm.z * wm.z;
    let t = c2 * (a2 - 1.0) + 1.0;
    a2 / (std::f32::consts::PI * t * t)
}

/// Smith's `Λ(w)`.
#[inline]
fn lambda(w: Vec3A, alpha: f32) -> f32 {
    let c2 = w.z * w.z;
    if c2 <= 0.0 {
        return f32::INFINITY;
    }
    let tan2 = ((1.0 - c2) / c2).max(0.0);
    0.5 * ((1.0 + alpha * alpha * tan2).sqrt() - 1.0)
}

/// `G1(w, wm)`: the share of microfacets of normal `wm` seen from `w` (zero if `w` sees their
/// back).
#[inline]
pub fn g1(w: Vec3A, wm: Vec3A, alpha: f32) -> f32 {
    if w.dot(wm) * w.z <= 0.0 {
        return 0.0;
    }
    1.0 / (1.0 + lambda(w, alpha))
}

/// The GGX reflection lobe without Fresnel: `D(wm) G1(wo) G1(wi) / (4 cosθo cosθi)`, zero
/// unless both directions are above the surface.
#[inline]
pub fn reflection(wo: Vec3A, wi: Vec3A, alpha: f32) -> f32 {
    if wo.z <= 0.0 || wi.z <= 0.0 {
        return 0.0;
    }
    let h = wo + wi;
    let len = h.length();
    if !(len > 0.0) {
        return 0.0;
    }
    let wm = h / len;
    d(wm, alpha) * g1(wo, wm, alpha) * g1(wi, wm, alpha) / (4.0 * wo.z * wi.z)
}

/// The density per steradian of a reflected direction `wi` sampled by [`sample_reflection`]:
/// `G1(wo) D(wm) / (4 cosθo)`.
#[inline]
pub fn reflection_pdf(wo: Vec3A, wi: Vec3A, alpha: f32) -> f32 {
    if wo.z <= 0.0 || wi.z <= 0.0 {
        return 0.0;
    }
    let h = wo + wi;
    let len = h.length();
    if !(len > 0.0) {
        return 0.0;
    }
    let wm = h / len;
    g1(wo, wm, alpha) * d(wm, alpha) / (4.0 * wo.z)
}

/// A microfacet normal distributed as the normals visible from `wo` (`wo.z > 0`), from `u` in
/// [0, 1)² (Heitz, "Sampling the GGX Distribution of Visible Normals", JCGT 2018).
#[inline]
pub fn sample_visible_normal(wo: Vec3A, alpha: f32, u: (f32, f32)) -> Vec3A {
    // The view direction in the stretched (α = 1) configuration.
    let vh = Vec3A::new(alpha * wo.x, alpha * wo.y, wo.z).normalize();
    let len2 = vh.x * vh.x + vh.y * vh.y;
    let t1 = if len2 > 0.0 {
        Vec3A::new(-vh.y, vh.x, 0.0) / len2.sqrt()
    } else {
        Vec3A::X
    };
    let t2 = cross(vh, t1);
    // A point on the projected hemisphere: a disk, its half behind vh squeezed.
    let r = u.0.sqrt();
    let phi = 2.0 * std::f32::consts::PI * u.1;
    let (sin_phi, cos_phi) = libm::sincosf(phi);
    let p1 = r * cos_phi;
    let s = 0.5 * (1.0 + vh.z);
    let p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * r * sin_phi;
    let nh = t1 * p1 + t2 * p2 + vh * (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
    // Back to the α configuration.
    Vec3A::new(alpha * nh.x, alpha * nh.y, nh.z.max(1e-6)).normalize()
}

/// `wo` reflected about `wm`.
#[inline]
pub fn reflect(wo: Vec3A, wm: Vec3A) -> Vec3A {
    wm * (2.0 * wo.dot(wm)) - wo
}

/// A reflected direction sampled through the visible normals; `None` when it falls below the
/// surface (its weight would be zero).
#[inline]
pub fn sample_reflection(wo: Vec3A, alpha: f32, u: (f32, f32)) -> Option<Vec3A> {
    if wo.z <= 0.0 {
        return None;
    }
    let wm = sample_visible_normal(wo, alpha, u);
    let wi = reflect(wo, wm);
    (wi.z > 0.0).then_some(wi)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ over the hemisphere of `g(w)` by a midpoint rule in (cosθ, φ): dω = dcosθ dφ.
    fn integrate(n: usize, g: impl Fn(Vec3A) -> f64) -> f64 {
        let mut sum = 0.0;
        for i in 0..n {
            for j in 0..4 * n {
                let z = (i as f64 + 0.5) / n as f64;
                let phi = (j as f64 + 0.5) / (4 * n) as f64 * std::f64::consts::TAU;
                let s = (1.0 - z * z).sqrt();
                let w = Vec3A::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, z as f32);
                sum += g(w);
            }
        }
        sum * (1.0 / n as f64) * (std::f64::consts::TAU / (4 * n) as f64)
    }

    #[test]
    fn the_normals_project_to_unit_area_and_the_pdf_integrates_to_one() {
        // ∫ D(wm) cosθm dωm = 2π ∫ D(θ) cosθ sinθ dθ = 1, on a fine grid in θ (D is narrow).
        for alpha in [0.02f32, 0.08, 0.3, 1.0] {
            let n = 200_000;
            let dt = std::f64::consts::FRAC_PI_2 / n as f64;
            let area: f64 = (0..n)
                .map(|i| {
                    let t = (i as f64 + 0.5) * dt;
                    let wm = Vec3A::new(t.sin() as f32, 0.0, t.cos() as f32);
                    d(wm, alpha) as f64 * t.cos() * t.sin() * dt
                })
                .sum::<f64>()
                * std::f64::consts::TAU;
            assert!((area - 1.0).abs() < 1e-3, "α {alpha}: {area}");
        }
        for alpha in [0.3f32, 0.7, 1.0] {
            let wo = Vec3A::new(0.5, -0.3, 0.7).normalize();
            // The pdf integrates to the share of samples that stay above the surface.
            let pdf = integrate(400, |wi| reflection_pdf(wo, wi, alpha) as f64);
            let m = 400;
            let kept = (0..m * m)
                .filter(|k| {
                    let u = (
                        ((k / m) as f32 + 0.5) / m as f32,
                        ((k % m) as f32 + 0.5) / m as f32,
                    );
                    sample_reflection(wo, alpha, u).is_some()
                })
                .count() as f64
                / (m * m) as f64;
            assert!(
                (pdf - kept).abs() < 5e-3,
                "α {alpha}: ∫pdf {pdf}, kept {kept}"
            );
            // Albedo at most what stays above the surface (no Fresnel: energy is lost to
            // masking only; single scattering loses much of it when rough).
            let albedo = integrate(400, |wi| (reflection(wo, wi, alpha) * wi.z) as f64);
            assert!(albedo <= kept + 2e-3 && albedo > 0.3, "α {alpha}: {albedo}");
        }
    }

    #[test]
    fn sampling_follows_the_pdf_and_the_lobe_is_reciprocal() {
        let alpha = 0.35;
        let wo = Vec3A::new(-0.2, 0.6, 0.5).normalize();
        // The frequency of samples in a cone around the mirror direction matches ∫ pdf there.
        let axis = Vec3A::new(-wo.x, -wo.y, wo.z);
        let inside = |w: Vec3A| w.dot(axis) > 0.9;
        let m = 400;
        let mut hits = 0;
        let mut total = 0;
        for i in 0..m {
            for j in 0..m {
                let u = ((i as f32 + 0.5) / m as f32, (j as f32 + 0.5) / m as f32);
                total += 1;
                if let Some(wi) = sample_reflection(wo, alpha, u) {
                    hits += inside(wi) as usize;
                    let (a, b) = (reflection(wo, wi, alpha), reflection(wi, wo, alpha));
                    assert!((a - b).abs() <= 1e-4 * a.max(1e-3), "{a} vs {b}");
                }
            }
        }
        let expect = integrate(600, |w| {
            if inside(w) {
                reflection_pdf(wo, w, alpha) as f64
            } else {
                0.0
            }
        });
        let frequency = hits as f64 / total as f64;
        assert!((frequency - expect).abs() < 5e-3, "{frequency} vs {expect}");
    }
}
