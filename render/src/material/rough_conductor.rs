//! A rough conductor, as Mitsuba 3's `src/bsdfs/roughconductor.cpp` (`RoughConductor`, with
//! `sample_visible = true`): microfacet reflection `f_r = Ks F(wo·wm) D(wm) G1(wo) G1(wi) /
//! (4 cosθo cosθi)`, `wm` the half vector, `F` the exact conductor Fresnel reflectance of
//! `eta + i k` per RGB channel, `D` GGX or Beckmann (anisotropic) and `G1` Mitsuba's Smith
//! term ([`Microfacet`]). It estimates the reflected radiance; `sample` draws a normal visible
//! from `wo` and reflects `wo` about it, with pdf `D(wm) G1(wo, wm) / (4 cosθo)` per steradian
//! of `wi`, and weight `Ks F G1(wi, wm)`. One-sided: the material returns a black BSDF on the
//! back.

use glam::Vec3A;

use super::bsdf::{BsdfSample, BsdfValue};
use super::fresnel::fresnel_conductor;
use super::microfacet::{Microfacet, reflect};

#[derive(Clone, Debug, PartialEq)]
pub struct RoughConductor {
    pub eta: Vec3A,
    pub k: Vec3A,
    /// `specular_reflectance`.
    pub ks: Vec3A,
    pub distribution: Microfacet,
}

/// The unit half vector of two directions, if they are not opposite.
#[inline]
pub(super) fn half_vector(wo: Vec3A, wi: Vec3A) -> Option<Vec3A> {
    let h = wo + wi;
    let len = h.length();
    (len > 0.0).then(|| h / len)
}

impl RoughConductor {
    #[inline(never)]
    pub fn f(&self, wo: Vec3A, wi: Vec3A) -> BsdfValue {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return BsdfValue::ZERO;
        }
        let Some(wm) = half_vector(wo, wi) else {
            return BsdfValue::ZERO;
        };
        let d = self.distribution.d(wm);
        if d == 0.0 {
            return BsdfValue::ZERO;
        }
        let g = self.distribution.g1(wo, wm) * self.distribution.g1(wi, wm);
        BsdfValue {
            colour: self.ks * fresnel_conductor(wo.dot(wm), self.eta, self.k),
            scale: d * g / (4.0 * wo.z * wi.z),
        }
    }

    /// `D(wm) G1(wo, wm) / (4 cosθo)`: the visible normals' density times the Jacobian of
    /// the reflection, `1 / (4 wi·wm)` (`wi·wm = wo·wm`).
    #[inline(never)]
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        let Some(wm) = half_vector(wo, wi) else {
            return 0.0;
        };
        if wo.dot(wm) <= 0.0 || wi.dot(wm) <= 0.0 {
            return 0.0;
        }
        self.distribution.d(wm) * self.distribution.g1(wo, wm) / (4.0 * wo.z)
    }

    #[inline(never)]
    pub fn sample(&self, wo: Vec3A, _uc: f32, u: (f32, f32)) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        let (wm, pdf_m) = self.distribution.sample(wo, u);
        let wi = reflect(wo, wm);
        if !(pdf_m > 0.0) || wi.z <= 0.0 {
            return None;
        }
        let pdf = pdf_m / (4.0 * wi.dot(wm));
        let weight = self.ks
            * fresnel_conductor(wo.dot(wm), self.eta, self.k)
            * self.distribution.g1(wi, wm);
        (pdf > 0.0 && pdf.is_finite()).then_some(BsdfSample {
            wi,
            weight,
            pdf,
            delta: false,
        })
    }
}

#[cfg(test)]
// Mitsuba's vectors as it prints them.
#[allow(clippy::excessive_precision, clippy::approx_constant)]
mod tests {
    use super::*;
    use crate::material::vectors::{self, EvalRow};
    use tessera_scene::{MicrofacetDistribution, Roughness};

    const CU_ETA: Vec3A = Vec3A::new(0.201005, 0.923750, 1.102215);
    const CU_K: Vec3A = Vec3A::new(3.913262, 2.453045, 2.142090);
    const AU_ETA: Vec3A = Vec3A::new(0.143036, 0.375307, 1.442045);
    const AU_K: Vec3A = Vec3A::new(3.982997, 2.385556, 1.603359);

    fn conductor(
        distribution: MicrofacetDistribution,
        au: f32,
        av: f32,
        eta: Vec3A,
        k: Vec3A,
    ) -> RoughConductor {
        RoughConductor {
            eta,
            k,
            ks: Vec3A::ONE,
            distribution: Microfacet::new(Roughness {
                distribution,
                alpha_u: au,
                alpha_v: av,
            }),
        }
    }

    /// (wo, wi, Mitsuba's eval = f·cosθi, pdf) rows of research 34 §4.
    type Row = EvalRow;

    fn check_eval(b: &RoughConductor, rows: &[Row]) {
        vectors::check_eval(rows, |wo, wi| b.f(wo, wi), |wo, wi| b.pdf(wo, wi));
    }

    /// (wo, u, Mitsuba's wi, pdf, weight).
    type SampleRow = ([f32; 3], (f32, f32), [f32; 3], f32, [f32; 3]);

    fn check_sample(b: &RoughConductor, rows: &[SampleRow]) {
        for &(wo, u, wi, pdf, weight) in rows {
            let s = b.sample(Vec3A::from(wo), 0.5, u).unwrap();
            vectors::check_sample(&s, wi, pdf, weight, 2e-4, 1e-3);
        }
    }

    const BELOW: Row = (
        [0.5, 0.0, -0.8660254],
        [-0.7071068, 8.659561e-17, 0.7071068],
        [0.0; 3],
        0.0,
    );

    #[test]
    fn mitsuba_vectors_beckmann_cu() {
        let b = conductor(MicrofacetDistribution::Beckmann, 0.3, 0.3, CU_ETA, CU_K);
        check_eval(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.5, 6.123234e-17, 0.8660254],
                    [0.9716172, 0.6325629, 0.5218702],
                    1.02098,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.6330222, 0.1116189, 0.7660444],
                    [0.876004, 0.5703952, 0.471199],
                    0.9208053,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    [-0.7424039, -0.5198368, 0.4226183],
                    [2.534079, 1.748724, 1.536004],
                    2.689257,
                ),
                (
                    [0.0, 0.0, 1.0],
                    [5.302876e-17, 0.8660254, 0.5],
                    [0.03684727, 0.0239891, 0.01979123],
                    0.03871928,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.7071068, 8.659561e-17, 0.7071068],
                    [0.828966, 0.5398576, 0.4464275],
                    0.8715764,
                ),
                BELOW,
            ],
        );
        check_sample(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    (0.3, 0.7),
                    [-0.2529736, -0.2015998, 0.9462357],
                    0.76935,
                    [0.9518903, 0.6196961, 0.5107432],
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    (0.8, 0.2),
                    [-0.883397, -0.4098163, 0.227289],
                    2.455101,
                    [0.8861343, 0.6474095, 0.5858386],
                ),
            ],
        );
    }

    #[test]
    fn mitsuba_vectors_ggx_cu() {
        let b = conductor(MicrofacetDistribution::Ggx, 0.3, 0.3, CU_ETA, CU_K);
        check_eval(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.5, 6.123234e-17, 0.8660254],
                    [0.9573105, 0.6232487, 0.5141858],
                    1.013435,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.6330222, 0.1116189, 0.7660444],
                    [0.7660912, 0.4988274, 0.4120774],
                    0.8178324,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    [-0.7424039, -0.5198368, 0.4226183],
                    [1.586069, 1.094519, 0.9613783],
                    1.842352,
                ),
                (
                    [0.0, 0.0, 1.0],
                    [5.302876e-17, 0.8660254, 0.5],
                    [0.06357663, 0.04139103, 0.03414797],
                    0.07104693,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.7071068, 8.659561e-17, 0.7071068],
                    [0.6863079, 0.4469526, 0.3696011],
                    0.7374713,
                ),
                BELOW,
            ],
        );
        check_sample(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    (0.3, 0.7),
                    [-0.5673875, 0.1495738, 0.8097523],
                    0.8437011,
                    [0.9405178, 0.6123512, 0.5055189],
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    (0.8, 0.2),
                    [-0.1355218, -0.4602675, 0.8773756],
                    0.1901996,
                    [0.9431949, 0.6157128, 0.5129569],
                ),
            ],
        );
    }

    #[test]
    fn mitsuba_vectors_default_and_anisotropic() {
        // Mitsuba's defaults: Beckmann, alpha 0.1, material "none" (eta 0, k 1).
        let b = conductor(
            MicrofacetDistribution::Beckmann,
            0.1,
            0.1,
            Vec3A::ZERO,
            Vec3A::ONE,
        );
        check_eval(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.5, 6.123234e-17, 0.8660254],
                    [9.188816; 3],
                    9.188816,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.6330222, 0.1116189, 0.7660444],
                    [3.029681; 3],
                    3.029681,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    [-0.8365163, -0.4829629, 0.258819],
                    [30.74637; 3],
                    30.74637,
                ),
            ],
        );
        check_sample(
            &b,
            &[(
                [0.5, 0.0, 0.8660254],
                (0.3, 0.7),
                [-0.4294443, -0.06551196, 0.900714],
                6.868425,
                [1.0; 3],
            )],
        );
        let a = conductor(MicrofacetDistribution::Ggx, 0.1, 0.4, AU_ETA, AU_K);
        check_eval(
            &a,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.6330222, 0.1116189, 0.7660444],
                    [0.7888266, 0.6542748, 0.26778],
                    0.8185077,
                ),
                (
                    [5.302876e-17, 0.8660254, 0.5],
                    [-0.1330222, -0.7544065, 0.6427876],
                    [0.5901371, 0.4910589, 0.2165597],
                    0.6445621,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    [-0.7424039, -0.5198368, 0.4226183],
                    [0.7388473, 0.6318634, 0.3341897],
                    0.8195133,
                ),
            ],
        );
        check_sample(
            &a,
            &[(
                [5.302876e-17, 0.8660254, 0.5],
                (0.3, 0.7),
                [-0.03514078, -0.7526494, 0.6574831],
                2.761796,
                [0.9178211, 0.7636091, 0.3361171],
            )],
        );
    }

    #[test]
    fn a_white_rough_conductor_loses_only_masked_energy() {
        // eta 0, k 1, Ks 1: F ≡ 1, so the albedo ∫ f cosθi dωi = E[G1(wi, wm)] over visible
        // normals (the sampling weight) is below 1 only by masking (and samples lost below the
        // surface). Reference: Mitsuba 3.9.1's mean sample weight over the same 128² midpoint
        // grid (scalar_rgb, `roughconductor`); tolerance 1e-3 absolute.
        let wo = Vec3A::new(0.5, 0.1, 0.8).normalize();
        for (dist, alpha, mitsuba) in [
            (MicrofacetDistribution::Ggx, 0.05, 0.999_680_9),
            (MicrofacetDistribution::Beckmann, 0.05, 1.0),
            (MicrofacetDistribution::Ggx, 0.5, 0.680_914_6),
            (MicrofacetDistribution::Beckmann, 0.5, 0.898_780_9),
        ] {
            let b = conductor(dist, alpha, alpha, Vec3A::ZERO, Vec3A::ONE);
            let m = 128;
            let mut albedo = 0.0f64;
            for k in 0..m * m {
                let u = (
                    ((k / m) as f32 + 0.5) / m as f32,
                    ((k % m) as f32 + 0.5) / m as f32,
                );
                if let Some(s) = b.sample(wo, 0.5, u) {
                    albedo += s.weight.x as f64;
                }
            }
            albedo /= (m * m) as f64;
            assert!(albedo <= 1.0 + 1e-6, "{dist:?} {alpha}: {albedo}");
            assert!(
                (albedo - mitsuba).abs() < 1e-3,
                "{dist:?} {alpha}: {albedo} vs {mitsuba}"
            );
        }
    }
}
