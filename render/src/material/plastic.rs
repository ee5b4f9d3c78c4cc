//! Smooth plastic, as Mitsuba 3's `src/bsdfs/plastic.cpp` (`SmoothPlastic`): a diffuse base of
//! reflectance `Kd` under a smooth dielectric coating of relative index `eta`. The coating
//! reflects `Ks F(cosθo)` as a Dirac mirror; the rest enters, scatters diffusely (internal
//! reflections at the coating included by Mitsuba's fit `fdr_int`, the hemispherical average of
//! the inside reflectance) and leaves:
//! `f_r = Kd / (1 − fdr_int) · (1 / π) · (1 / eta²) · (1 − F(cosθo)) (1 − F(cosθi))`
//! (`nonlinear`: `Kd / (1 − Kd fdr_int)`, the colour shift of repeated internal bounces).
//! `sample` chooses the mirror with Mitsuba's probability `F w_s / (F w_s + (1 − F)(1 − w_s))`,
//! `w_s = mean(Ks) / (mean(Kd) + mean(Ks))`, else a cosine-distributed direction; `pdf` is the
//! diffuse share times `cosθi / π` per steradian. One-sided.

use glam::Vec3A;

use super::bsdf::{BsdfSample, BsdfValue};
use super::diffuse::cosine_hemisphere;
use super::fresnel::{fresnel_dielectric, fresnel_diffuse_reflectance, mirror};

#[derive(Clone, Debug, PartialEq)]
pub struct Plastic {
    /// `diffuse_reflectance` divided by Mitsuba's internal-scattering factor
    /// `1 − fdr_int` (or `1 − Kd fdr_int` when nonlinear).
    pub diffuse: Vec3A,
    /// `specular_reflectance`.
    pub ks: Vec3A,
    pub eta: f32,
    /// Mitsuba's `specular_sampling_weight` `w_s`.
    pub specular_sampling_weight: f32,
}

/// Mitsuba's `specular_sampling_weight`: `mean(Ks) / (mean(Kd) + mean(Ks))` (RGB means; 1
/// if both are black). Mitsuba takes the mean of a whole texture; here it is that of the
/// value at the point (only the variance differs).
#[inline]
pub fn specular_sampling_weight(kd: Vec3A, ks: Vec3A) -> f32 {
    let (d, s) = (kd.element_sum() / 3.0, ks.element_sum() / 3.0);
    if d + s > 0.0 { s / (d + s) } else { 1.0 }
}

/// The probability of sampling the specular lobe when its reflectance (or transmittance
/// complement) is `f` (Mitsuba's `prob_specular`).
#[inline]
pub fn specular_probability(f: f32, w_s: f32) -> f32 {
    let (ps, pd) = (f * w_s, (1.0 - f) * (1.0 - w_s));
    if ps + pd > 0.0 { ps / (ps + pd) } else { 1.0 }
}

/// `Kd` divided by the internal-scattering factor for internal reflectance `ri`.
#[inline]
pub fn internal_scattering(kd: Vec3A, ri: f32, nonlinear: bool) -> Vec3A {
    if nonlinear {
        kd / (Vec3A::ONE - kd * ri)
    } else {
        kd / (1.0 - ri)
    }
}

impl Plastic {
    pub fn new(kd: Vec3A, ks: Vec3A, eta: f32, nonlinear: bool) -> Plastic {
        let fdr_int = fresnel_diffuse_reflectance(1.0 / eta);
        Plastic {
            diffuse: internal_scattering(kd, fdr_int, nonlinear),
            ks,
            eta,
            specular_sampling_weight: specular_sampling_weight(kd, ks),
        }
    }

    /// The diffuse part (the specular one is Dirac).
    #[inline(never)]
    pub fn f(&self, wo: Vec3A, wi: Vec3A) -> BsdfValue {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return BsdfValue::ZERO;
        }
        let fo = fresnel_dielectric(wo.z, self.eta).0;
        let fi = fresnel_dielectric(wi.z, self.eta).0;
        BsdfValue {
            colour: self.diffuse,
            scale: std::f32::consts::FRAC_1_PI * (1.0 - fo) * (1.0 - fi) / (self.eta * self.eta),
        }
    }

    #[inline(never)]
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        let fo = fresnel_dielectric(wo.z, self.eta).0;
        let p_diffuse = 1.0 - specular_probability(fo, self.specular_sampling_weight);
        p_diffuse * wi.z * std::f32::consts::FRAC_1_PI
    }

    #[inline(never)]
    pub fn sample(&self, wo: Vec3A, uc: f32, u: (f32, f32)) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        let fo = fresnel_dielectric(wo.z, self.eta).0;
        let p_specular = specular_probability(fo, self.specular_sampling_weight);
        if uc < p_specular {
            return Some(BsdfSample {
                wi: mirror(wo),
                weight: self.ks * (fo / p_specular),
                pdf: p_specular,
                delta: true,
            });
        }
        let wi = cosine_hemisphere(u);
        let pdf = (1.0 - p_specular) * wi.z * std::f32::consts::FRAC_1_PI;
        if !(pdf > 0.0) {
            return None;
        }
        let f = self.f(wo, wi);
        Some(BsdfSample {
            wi,
            weight: f.colour * (f.scale * wi.z / pdf),
            pdf,
            delta: false,
        })
    }
}

#[cfg(test)]
// Mitsuba's vectors as it prints them, in tables of tuples.
#[allow(
    clippy::excessive_precision,
    clippy::approx_constant,
    clippy::type_complexity
)]
mod tests {
    use super::*;
    use crate::material::vectors::{self, EvalRow};

    /// Mitsuba's default `eta`: polypropylene 1.49 over air 1.000277.
    const ETA: f32 = 1.49 / 1.000277;

    fn check_eval(b: &Plastic, rows: &[EvalRow]) {
        vectors::check_eval(rows, |wo, wi| b.f(wo, wi), |wo, wi| b.pdf(wo, wi));
    }

    fn check_sample(b: &Plastic, rows: &[([f32; 3], f32, [f32; 3], f32, [f32; 3], bool)]) {
        for &(wo, uc, wi, pdf, weight, delta) in rows {
            let s = b.sample(Vec3A::from(wo), uc, (0.3, 0.7)).unwrap();
            assert_eq!(s.delta, delta);
            vectors::check_sample(&s, wi, pdf, weight, 1e-5, 1e-4);
        }
    }

    #[test]
    fn mitsuba_vectors_default() {
        // research 34 §5, `{"type": "plastic"}`: Kd 0.5, Ks 1.
        let b = Plastic::new(Vec3A::splat(0.5), Vec3A::ONE, ETA, false);
        check_eval(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.7071068, 8.659561e-17, 0.7071068],
                    [0.1130752; 3],
                    0.2076933,
                ),
                (
                    [0.0, 0.0, 1.0],
                    [5.302876e-17, 0.8660254, 0.5],
                    [0.07682607; 3],
                    0.1473033,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    [-0.1631759, -0.05939117, 0.9848078],
                    [0.1241839; 3],
                    0.1876528,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    [-0.7071068, 8.659561e-17, 0.7071068],
                    [0.0; 3],
                    0.0,
                ),
            ],
        );
        check_sample(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    0.05,
                    [-0.5, 0.0, 0.8660254],
                    0.07724285,
                    [0.5200865; 3],
                    true,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    0.5,
                    [-0.2828427, 0.2828427, 0.9165152],
                    0.2692013,
                    [0.5499219; 3],
                    false,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    0.2,
                    [-0.8365163, -0.4829629, 0.258819],
                    0.4013768,
                    [0.6255382; 3],
                    true,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    0.5,
                    [-0.2828427, 0.2828427, 0.9165152],
                    0.1746398,
                    [0.6614231; 3],
                    false,
                ),
            ],
        );
    }

    #[test]
    fn mitsuba_vectors_nonlinear_and_specular_reflectance() {
        let kd = Vec3A::new(0.8, 0.4, 0.1);
        let b = Plastic::new(kd, Vec3A::ONE, 1.6 / 1.000277, true);
        check_eval(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.7071068, 8.659561e-17, 0.7071068],
                    [0.1298375, 0.04206819, 0.008320514],
                    0.1984771,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    [-0.1631759, -0.05939117, 0.9848078],
                    [0.141436, 0.0458262, 0.009063798],
                    0.1693244,
                ),
            ],
        );
        check_sample(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    0.01,
                    [-0.5, 0.0, 0.8660254],
                    0.1181893,
                    [0.4644387; 3],
                    true,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    0.9,
                    [-0.2828427, 0.2828427, 0.9165152],
                    0.2572558,
                    [0.6615636, 0.214351, 0.0423957],
                    false,
                ),
            ],
        );
        let b = Plastic::new(kd, Vec3A::splat(0.5), ETA, false);
        check_eval(
            &b,
            &[(
                [0.5, 0.0, 0.8660254],
                [-0.7071068, 8.659561e-17, 0.7071068],
                [0.1809204, 0.09046018, 0.02261505],
                0.21471,
            )],
        );
        check_sample(
            &b,
            &[
                (
                    [0.8365163, 0.4829629, 0.258819],
                    0.01,
                    [-0.8365163, -0.4829629, 0.258819],
                    0.2789294,
                    [0.4500718; 3],
                    true,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    0.9,
                    [-0.2828427, 0.2828427, 0.9165152],
                    0.2103621,
                    [0.8785675, 0.4392838, 0.1098209],
                    false,
                ),
            ],
        );
    }

    #[test]
    fn a_black_plastic_reflects_the_coating_fresnel() {
        // Kd 0, Ks 1: only the coating's mirror, of weight F(cosθo) on every sample.
        let b = Plastic::new(Vec3A::ZERO, Vec3A::ONE, 1.5, false);
        for c in [0.1f32, 0.5, 0.9, 1.0] {
            let wo = Vec3A::new((1.0 - c * c).sqrt(), 0.0, c);
            let f = fresnel_dielectric(c, 1.5).0;
            let mut albedo = 0.0;
            let n = 64;
            for k in 0..n {
                if let Some(s) = b.sample(wo, (k as f32 + 0.5) / n as f32, (0.3, 0.6)) {
                    albedo += s.weight.x / n as f32;
                }
            }
            assert!((albedo - f).abs() < 1e-5, "{c}: {albedo} vs {f}");
        }
    }
}
