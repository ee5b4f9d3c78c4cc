//! Microfacet distributions. The free functions are the isotropic GGX (Trowbridge–Reitz)
//! distribution of the `Glossy` model, with the separable Smith masking term and sampling of
//! the visible normals (Heitz 2018); their bits are pinned by the estimator's digests, so they
//! stay as they are. [`Microfacet`] is Mitsuba 3's `MicrofacetDistribution`
//! (`include/mitsuba/render/microfacet.h`): GGX or Beckmann, anisotropic (`alpha_u` along the
//! shading frame's tangent, `alpha_v` along its bitangent), Mitsuba's Smith `G1` (for Beckmann
//! its rational approximation) and its visible-normal sampling (`sample_visible = true`), used
//! by the models that follow Mitsuba (`rough_conductor.rs`, `rough_plastic.rs`,
//! `rough_dielectric.rs`). Directions are local (z along the normal).

use glam::Vec3A;
use tessera_scene::unfused::cross;
use tessera_scene::{MicrofacetDistribution, Roughness};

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

/// Mitsuba 3's `MicrofacetDistribution` with `sample_visible = true`: the distribution of
/// microfacet normals `D`, Smith's separable masking `G1`, and sampling of the normals visible
/// from a direction, with their density per steradian of normals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Microfacet {
    pub distribution: MicrofacetDistribution,
    pub alpha_u: f32,
    pub alpha_v: f32,
}

impl Microfacet {
    /// The distribution a description asks for, its roughness clamped to at least 1e-4 as
    /// Mitsuba's `configure()` does.
    pub fn new(r: Roughness) -> Microfacet {
        Microfacet {
            distribution: r.distribution,
            alpha_u: r.alpha_u.max(1e-4),
            alpha_v: r.alpha_v.max(1e-4),
        }
    }

    pub fn isotropic(distribution: MicrofacetDistribution, alpha: f32) -> Microfacet {
        Microfacet::new(Roughness {
            distribution,
            alpha_u: alpha,
            alpha_v: alpha,
        })
    }

    /// `D(wm)`, the density of normals per unit projected area (Mitsuba's `eval`; zero where
    /// `D cosθm ≤ 1e-20`).
    #[inline]
    pub fn d(&self, wm: Vec3A) -> f32 {
        let (au, av) = (self.alpha_u, self.alpha_v);
        let c2 = wm.z * wm.z;
        let (x, y) = (wm.x / au, wm.y / av);
        let result = match self.distribution {
            MicrofacetDistribution::Beckmann => {
                (-(x * x + y * y) / c2).exp() / (std::f32::consts::PI * au * av * c2 * c2)
            }
            MicrofacetDistribution::Ggx => {
                let t = x * x + y * y + c2;
                1.0 / (std::f32::consts::PI * au * av * t * t)
            }
        };
        if result * wm.z > 1e-20 { result } else { 0.0 }
    }

    /// Smith's `G1(v, wm)` (Mitsuba's `smith_g1`): exact for GGX, Mitsuba's rational
    /// approximation for Beckmann; 1 at normal incidence, 0 if `v` sees the back of `wm`.
    #[inline]
    pub fn g1(&self, v: Vec3A, wm: Vec3A) -> f32 {
        if v.dot(wm) * v.z <= 0.0 {
            return 0.0;
        }
        let xy_alpha_2 = (self.alpha_u * v.x).powi(2) + (self.alpha_v * v.y).powi(2);
        if xy_alpha_2 == 0.0 {
            return 1.0;
        }
        let tan_theta_alpha_2 = xy_alpha_2 / (v.z * v.z);
        match self.distribution {
            MicrofacetDistribution::Beckmann => {
                let a = 1.0 / tan_theta_alpha_2.sqrt();
                if a >= 1.6 {
                    1.0
                } else {
                    let a2 = a * a;
                    (3.535 * a + 2.181 * a2) / (1.0 + 2.276 * a + 2.577 * a2)
                }
            }
            MicrofacetDistribution::Ggx => 2.0 / (1.0 + (1.0 + tan_theta_alpha_2).sqrt()),
        }
    }

    /// The density per steradian of normals `wm` that [`sample`](Self::sample) returns for
    /// `wi` (`wi.z > 0`): `D(wm) G1(wi, wm) |wi·wm| / cosθi`.
    #[inline]
    pub fn pdf(&self, wi: Vec3A, wm: Vec3A) -> f32 {
        self.d(wm) * self.g1(wi, wm) * wi.dot(wm).abs() / wi.z
    }

    /// A normal distributed as those visible from `wi` (`wi.z > 0`), and its density per
    /// steradian, from `u` in [0, 1)²: Mitsuba's stretch, `sample_visible_11`, rotate and
    /// unstretch (GGX: Heitz's concentric-disk method; Beckmann: Jakob's Newton inversion in
    /// the erf domain).
    #[inline]
    pub fn sample(&self, wi: Vec3A, u: (f32, f32)) -> (Vec3A, f32) {
        let (au, av) = (self.alpha_u, self.alpha_v);
        let wi_p = Vec3A::new(au * wi.x, av * wi.y, wi.z).normalize();
        let (sin_phi, cos_phi) = sincos_phi(wi_p);
        let (sx, sy) = self.sample_visible_11(wi_p.z, u);
        let slope_x = (cos_phi * sx - sin_phi * sy) * au;
        let slope_y = (sin_phi * sx + cos_phi * sy) * av;
        let wm = Vec3A::new(-slope_x, -slope_y, 1.0).normalize();
        (wm, self.pdf(wi, wm))
    }

    /// A slope visible from `cos_theta_i` in the unit-roughness configuration.
    fn sample_visible_11(&self, cos_theta_i: f32, u: (f32, f32)) -> (f32, f32) {
        match self.distribution {
            MicrofacetDistribution::Beckmann => {
                let tan_theta_i = (1.0 - cos_theta_i * cos_theta_i).max(0.0).sqrt() / cos_theta_i;
                let cot_theta_i = 1.0 / tan_theta_i;
                let maxval = libm::erff(cot_theta_i);
                let ux = u.0.clamp(1e-6, 1.0 - 1e-6);
                let uy = u.1.clamp(1e-6, 1.0 - 1e-6);
                let inv_sqrt_pi = 0.564_189_6_f32;
                let mut x = maxval - (maxval + 1.0) * libm::erff((-ux.ln()).sqrt());
                let ux = ux
                    * (1.0
                        + maxval
                        + inv_sqrt_pi * tan_theta_i * (-cot_theta_i * cot_theta_i).exp());
                for _ in 0..3 {
                    let slope = erfinv(x);
                    let value = 1.0 + x + inv_sqrt_pi * tan_theta_i * (-slope * slope).exp() - ux;
                    let derivative = 1.0 - slope * tan_theta_i;
                    x -= value / derivative;
                }
                (erfinv(x), erfinv(2.0 * uy - 1.0))
            }
            MicrofacetDistribution::Ggx => {
                let p = super::diffuse::cosine_hemisphere(u);
                let (px, mut py) = (p.x, p.y);
                let s = 0.5 * (1.0 + cos_theta_i);
                let lo = (1.0 - px * px).max(0.0).sqrt();
                py = lo + (py - lo) * s;
                let (x, y) = (px, py);
                let z = (1.0 - x * x - y * y).max(0.0).sqrt();
                let sin_theta_i = (1.0 - cos_theta_i * cos_theta_i).max(0.0).sqrt();
                let norm = 1.0 / (sin_theta_i * y + cos_theta_i * z);
                ((cos_theta_i * y - sin_theta_i * z) * norm, x * norm)
            }
        }
    }
}

/// `(sinφ, cosφ)` of a direction (Mitsuba's `Frame3f::sincos_phi`: φ = 0 on the axis).
#[inline]
fn sincos_phi(v: Vec3A) -> (f32, f32) {
    let sin_theta_2 = v.x * v.x + v.y * v.y;
    if sin_theta_2 <= 4.0 * f32::EPSILON {
        return (0.0, 1.0);
    }
    let inv = 1.0 / sin_theta_2.sqrt();
    ((v.y * inv).clamp(-1.0, 1.0), (v.x * inv).clamp(-1.0, 1.0))
}

/// The inverse error function (Giles, "Approximating the erfinv function", 2010, the
/// single-precision fit that Dr.Jit uses).
#[inline]
#[allow(clippy::excessive_precision)]
pub fn erfinv(x: f32) -> f32 {
    let mut w = -((1.0 - x) * (1.0 + x)).ln();
    let p = if w < 5.0 {
        w -= 2.5;
        let mut p = 2.810_226_4e-8;
        p = 3.432_739_4e-7 + p * w;
        p = -3.523_387_7e-6 + p * w;
        p = -4.391_506_5e-6 + p * w;
        p = 0.000_218_580_87 + p * w;
        p = -0.001_253_725 + p * w;
        p = -0.004_177_681_6 + p * w;
        p = 0.246_640_73 + p * w;
        1.501_409_4 + p * w
    } else {
        w = w.sqrt() - 3.0;
        let mut p = -0.000_200_214_26;
        p = 0.000_100_950_56 + p * w;
        p = 0.001_349_343_2 + p * w;
        p = -0.003_673_428_4 + p * w;
        p = 0.005_739_507_7 + p * w;
        p = -0.007_622_461 + p * w;
        p = 0.009_438_870_5 + p * w;
        p = 1.001_674_1 + p * w;
        2.832_976_8 + p * w
    };
    p * x
}

/// `wi` refracted through a microfacet of normal `wm` (Mitsuba's `refract(wi, m, cosθt,
/// eta_ti)`, `cos_t` and `eta_ti` from [`super::fresnel::fresnel_dielectric`]).
#[inline]
pub fn refract(wi: Vec3A, wm: Vec3A, cos_t: f32, eta_ti: f32) -> Vec3A {
    wm * (wi.dot(wm) * eta_ti + cos_t) - wi * eta_ti
}

/// Gauss–Legendre nodes and weights on [-1, 1] (Newton's iteration on the Legendre
/// polynomial, in f64), as Mitsuba's `quad::gauss_legendre`.
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut nodes = vec![0.0; n];
    let mut weights = vec![0.0; n];
    for i in 0..n {
        // Chebyshev-like initial guess, then Newton.
        let mut x = -(std::f64::consts::PI * (4 * i + 3) as f64 / (4 * n + 2) as f64).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0f64, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let p = if n == 0 { 1.0 } else { p1 };
            let pm1 = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (x * p - pm1) / (x * x - 1.0);
            let step = p / dp;
            x -= step;
            if step.abs() < 1e-15 {
                break;
            }
        }
        nodes[i] = x;
        weights[i] = 2.0 / ((1.0 - x * x) * dp * dp);
    }
    (nodes, weights)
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
