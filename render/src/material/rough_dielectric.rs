//! A rough dielectric interface, as Mitsuba 3's `src/bsdfs/roughdielectric.cpp`
//! (`RoughDielectric`, visible-normal sampling, radiance transport): microfacet reflection and
//! refraction (Walter et al. 2007). `eta` is the relative index `η_t / η_i` across the
//! interface seen from `wo`'s side (the material inverts it on the back). With `wm` the
//! generalized half vector (`wo + wi` on reflection, `wo + eta wi` on refraction, turned to
//! +z):
//! - reflection: `f_r = Ks F(wo·wm) D(wm) G1(wo) G1(wi) / (4 cosθo cosθi)`;
//! - refraction: `f_t = Tf (1 − F) D G1(wo) G1(wi) |wo·wm| |wi·wm| / (cosθo |cosθi| (wo·wm +
//!   eta wi·wm)²)` — Mitsuba's radiance-mode factor `(η_i/η_t)² = 1/eta²` times the
//!   Jacobian's `eta²` (so `f_t(wo, wi) / η_o² = f_t(wi, wo) / η_i²`, `η_o`, `η_i` the indices on the sides of `wo`
//!   and `wi`, the reverse evaluated from the other side with the inverted index).
//!
//! `sample` draws a normal visible from `wo`, reflects with probability `F(wo·wm)` (Mitsuba:
//! `uc ≤ F`) and refracts otherwise; its pdf per steradian is the visible normals' density
//! times `F` or `1 − F` times the half-vector Jacobian, its weight `Ks G1(wi)` or
//! `Tf G1(wi) / eta²`.

use glam::Vec3A;

use super::bsdf::{BsdfSample, BsdfValue};
use super::fresnel::fresnel_dielectric;
use super::microfacet::{Microfacet, reflect, refract};

#[derive(Clone, Debug, PartialEq)]
pub struct RoughDielectric {
    pub eta: f32,
    /// `specular_reflectance`.
    pub ks: Vec3A,
    /// `specular_transmittance`.
    pub tf: Vec3A,
    pub distribution: Microfacet,
}

impl RoughDielectric {
    /// The generalized half vector of `wo` and `wi`, turned to +z, and whether it is a
    /// reflection.
    #[inline]
    fn half_vector(&self, wo: Vec3A, wi: Vec3A) -> Option<(Vec3A, bool)> {
        let reflect = wi.z > 0.0;
        let h = wo + wi * if reflect { 1.0 } else { self.eta };
        let len = h.length();
        if !(len > 0.0) {
            return None;
        }
        let wm = h / len;
        Some((if wm.z < 0.0 { -wm } else { wm }, reflect))
    }

    #[inline(never)]
    pub fn f(&self, wo: Vec3A, wi: Vec3A) -> BsdfValue {
        if wo.z <= 0.0 || wi.z == 0.0 {
            return BsdfValue::ZERO;
        }
        let Some((wm, reflect)) = self.half_vector(wo, wi) else {
            return BsdfValue::ZERO;
        };
        let d = self.distribution.d(wm);
        let f = fresnel_dielectric(wo.dot(wm), self.eta).0;
        let g = self.distribution.g1(wo, wm) * self.distribution.g1(wi, wm);
        if reflect {
            BsdfValue {
                colour: self.ks,
                scale: f * d * g / (4.0 * wo.z * wi.z),
            }
        } else {
            let (cos_om, cos_im) = (wo.dot(wm), wi.dot(wm));
            let denom = cos_om + self.eta * cos_im;
            BsdfValue {
                colour: self.tf,
                scale: ((1.0 - f) * d * g * cos_om * cos_im / (wo.z * denom * denom * wi.z)).abs(),
            }
        }
    }

    #[inline(never)]
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        if wo.z <= 0.0 || wi.z == 0.0 {
            return 0.0;
        }
        let Some((wm, reflect)) = self.half_vector(wo, wi) else {
            return 0.0;
        };
        let (cos_om, cos_im) = (wo.dot(wm), wi.dot(wm));
        if cos_om <= 0.0 || cos_im * wi.z <= 0.0 {
            return 0.0;
        }
        let dwm_dwi = if reflect {
            1.0 / (4.0 * cos_im)
        } else {
            let denom = cos_om + self.eta * cos_im;
            self.eta * self.eta * cos_im / (denom * denom)
        };
        let f = fresnel_dielectric(cos_om, self.eta).0;
        let p = self.distribution.pdf(wo, wm) * if reflect { f } else { 1.0 - f };
        p * dwm_dwi.abs()
    }

    #[inline(never)]
    pub fn sample(&self, wo: Vec3A, uc: f32, u: (f32, f32)) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        let (wm, pdf_m) = self.distribution.sample(wo, u);
        if !(pdf_m > 0.0) {
            return None;
        }
        let cos_om = wo.dot(wm);
        let (f, cos_t, eta_it, eta_ti) = fresnel_dielectric(cos_om, self.eta);
        let (wi, weight, pdf) = if uc <= f {
            let wi = reflect(wo, wm);
            (wi, self.ks, pdf_m * f / (4.0 * wi.dot(wm)))
        } else {
            let wi = refract(wo, wm, cos_t, eta_ti);
            let cos_im = wi.dot(wm);
            let denom = cos_om + eta_it * cos_im;
            let dwm_dwi = eta_it * eta_it * cos_im / (denom * denom);
            (
                wi,
                self.tf * (eta_ti * eta_ti),
                pdf_m * (1.0 - f) * dwm_dwi.abs(),
            )
        };
        let g1 = self.distribution.g1(wi, wm);
        (g1 > 0.0 && pdf > 0.0 && pdf.is_finite()).then_some(BsdfSample {
            wi,
            weight: weight * g1,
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
    use tessera_scene::MicrofacetDistribution;

    /// Mitsuba's default: bk7 1.5046 over air 1.000277.
    const ETA: f32 = 1.5046 / 1.000277;

    fn glass(dist: MicrofacetDistribution, alpha: f32, eta: f32) -> RoughDielectric {
        RoughDielectric {
            eta,
            ks: Vec3A::ONE,
            tf: Vec3A::ONE,
            distribution: Microfacet::isotropic(dist, alpha),
        }
    }

    /// Mitsuba's `wi.z < 0` (inside) is our back side: both directions mirrored through the
    /// tangent plane and the index inverted.
    fn to_ours(wo: [f32; 3], wi: [f32; 3]) -> (Vec3A, Vec3A, bool) {
        let (wo, wi) = (Vec3A::from(wo), Vec3A::from(wi));
        if wo.z < 0.0 {
            let flip = Vec3A::new(1.0, 1.0, -1.0);
            (wo * flip, wi * flip, false)
        } else {
            (wo, wi, true)
        }
    }

    fn check_eval(
        dist: MicrofacetDistribution,
        alpha: f32,
        rows: &[([f32; 3], [f32; 3], f32, f32)],
    ) {
        for &(wo, wi, eval, pdf) in rows {
            let (wo, wi, front) = to_ours(wo, wi);
            let b = glass(dist, alpha, if front { ETA } else { 1.0 / ETA });
            let got = b.f(wo, wi).value().x * wi.z.abs();
            assert!(
                (got - eval).abs() <= 1e-4 * eval.max(1e-6),
                "{wo} {wi}: {got} vs {eval}"
            );
            let p = b.pdf(wo, wi);
            assert!(
                (p - pdf).abs() <= 1e-4 * pdf.max(1e-6),
                "{wo} {wi}: {p} vs {pdf}"
            );
        }
    }

    fn check_sample(
        dist: MicrofacetDistribution,
        alpha: f32,
        rows: &[([f32; 3], f32, [f32; 3], f32, f32)],
    ) {
        for &(wo, uc, wi, pdf, weight) in rows {
            let (wo, wi, front) = to_ours(wo, wi);
            let b = glass(dist, alpha, if front { ETA } else { 1.0 / ETA });
            let s = b.sample(wo, uc, (0.3, 0.7)).unwrap();
            assert!((s.wi - wi).length() < 2e-4, "{} vs {wi}", s.wi);
            assert!((s.pdf - pdf).abs() <= 1e-3 * pdf, "{} vs {pdf}", s.pdf);
            assert!(
                (s.weight.x - weight).abs() <= 1e-3 * weight,
                "{} vs {weight}",
                s.weight
            );
        }
    }

    #[test]
    fn mitsuba_vectors_beckmann() {
        let b = MicrofacetDistribution::Beckmann;
        check_eval(
            b,
            0.3,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.5, 6.123234e-17, 0.8660254],
                    0.04295034,
                    0.04295035,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.6330222, 0.1116189, 0.7660444],
                    0.04010223,
                    0.04010223,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.3321611, 4.067801e-17, -0.9432227],
                    10.45242,
                    23.6493,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.4924039, 0.08682409, -0.8660254],
                    0.3454505,
                    0.7816048,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    [-0.7660444, 9.381339e-17, -0.6427876],
                    0.1984413,
                    0.1984412,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    [-0.7071068, 8.659561e-17, 0.7071068],
                    16.02035,
                    7.080604,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    [0.3368241, 0.05939117, 0.9396926],
                    0.0,
                    0.0,
                ),
            ],
        );
        check_sample(
            b,
            0.3,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    0.01,
                    [-0.2529736, -0.2015998, 0.9462357],
                    0.03156311,
                    1.0,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    0.5,
                    [-0.3799054, 0.03876434, -0.9242128],
                    20.94011,
                    0.4419758,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    0.5,
                    [-0.6747602, -0.06311069, 0.7353337],
                    6.589492,
                    2.262567,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    0.01,
                    [-0.2529736, -0.2015998, -0.9462357],
                    0.03392041,
                    1.0,
                ),
            ],
        );
        check_eval(
            b,
            0.1,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.3321611, 4.067801e-17, -0.9432227],
                    94.06805,
                    212.8353,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.5, 6.123234e-17, 0.8660254],
                    0.3865531,
                    0.3865531,
                ),
            ],
        );
        check_sample(
            b,
            0.1,
            &[(
                [0.5, 0.0, 0.8660254],
                0.5,
                [-0.3468659, 0.01342596, -0.9378186],
                168.432,
                0.4419758,
            )],
        );
    }

    #[test]
    fn mitsuba_vectors_ggx() {
        let g = MicrofacetDistribution::Ggx;
        check_eval(
            g,
            0.3,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.5, 6.123234e-17, 0.8660254],
                    0.04231792,
                    0.04263296,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.6330222, 0.1116189, 0.7660444],
                    0.03507058,
                    0.03561763,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.3321611, 4.067801e-17, -0.9432227],
                    10.34634,
                    23.47443,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.4924039, 0.08682409, -0.8660254],
                    0.9327274,
                    2.126069,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    [-0.7660444, 9.381339e-17, -0.6427876],
                    0.1490885,
                    0.1537096,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    [-0.7071068, 8.659561e-17, 0.7071068],
                    14.66009,
                    6.62205,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    [0.3368241, 0.05939117, 0.9396926],
                    0.0,
                    0.0,
                ),
            ],
        );
        check_sample(
            g,
            0.3,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    0.01,
                    [-0.5673875, 0.1495738, 0.8097523],
                    0.03609148,
                    0.9884566,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    0.5,
                    [-0.3174492, -0.03319885, -0.9476939],
                    18.17568,
                    0.4408535,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    0.5,
                    [-0.7793989, 0.06061148, 0.6235892],
                    3.321215,
                    2.187763,
                ),
                (
                    [0.5, 0.0, -0.8660254],
                    0.01,
                    [-0.5673875, 0.1495738, -0.8097523],
                    0.05754947,
                    0.9884566,
                ),
            ],
        );
    }

    #[test]
    fn refraction_obeys_generalized_reciprocity() {
        // f(wo, wi) / η_o² = f(wi, wo) / η_i², η the index on each direction's side; the
        // reverse seen from inside: both directions mirrored, the index inverted.
        for dist in [
            MicrofacetDistribution::Ggx,
            MicrofacetDistribution::Beckmann,
        ] {
            let outside = glass(dist, 0.3, 1.5);
            let inside = glass(dist, 0.3, 1.0 / 1.5);
            let flip = Vec3A::new(1.0, 1.0, -1.0);
            let wo = Vec3A::new(0.3, -0.2, 0.9).normalize();
            for wi in [
                Vec3A::new(-0.2, 0.1, -0.95).normalize(),
                Vec3A::new(-0.4, 0.3, -0.8).normalize(),
                Vec3A::new(0.1, 0.2, -0.9).normalize(),
            ] {
                // wo outside (η_o = 1), wi inside (η_i = 1.5).
                let a = outside.f(wo, wi).value().x;
                let b = inside.f(wi * flip, wo * flip).value().x;
                assert!(a > 0.0);
                assert!(
                    (a - b / (1.5 * 1.5)).abs() <= 1e-4 * a,
                    "{dist:?}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn a_white_furnace_loses_only_masking() {
        // Ks = Tf = 1 and radiance scaling undone (× eta² on refraction): the energy that
        // leaves is the masking-limited share, ≤ 1 and near 1 when smooth. 256² grid × 16 uc.
        for (dist, alpha, floor) in [
            (MicrofacetDistribution::Ggx, 0.05, 0.995),
            (MicrofacetDistribution::Beckmann, 0.05, 0.995),
            (MicrofacetDistribution::Ggx, 0.5, 0.8),
            (MicrofacetDistribution::Beckmann, 0.5, 0.8),
        ] {
            let b = glass(dist, alpha, 1.5);
            let wo = Vec3A::new(0.4, 0.0, 0.9165).normalize();
            let (m, n) = (128, 16);
            let mut albedo = 0.0f64;
            for k in 0..m * m * n {
                let j = k / n;
                let u = (
                    ((j / m) as f32 + 0.5) / m as f32,
                    ((j % m) as f32 + 0.5) / m as f32,
                );
                let uc = ((k % n) as f32 + 0.5) / n as f32;
                if let Some(s) = b.sample(wo, uc, u) {
                    let undo = if s.wi.z < 0.0 { 1.5f64 * 1.5 } else { 1.0 };
                    albedo += s.weight.x as f64 * undo;
                }
            }
            albedo /= (m * m * n) as f64;
            assert!(
                albedo <= 1.0 + 2e-3 && albedo > floor,
                "{dist:?} {alpha}: {albedo}"
            );
        }
    }
}
