//! Rough plastic, as Mitsuba 3's `src/bsdfs/roughplastic.cpp` (`RoughPlastic`, visible-normal
//! sampling): a diffuse base of reflectance `Kd` under a rough dielectric coating of relative
//! index `eta`,
//! `f_r = Ks F(wo·wm) D(wm) G1(wo) G1(wi) / (4 cosθo cosθi)
//!      + Kd / (1 − Ri) · (1 / π) · (1 / eta²) · T(cosθo) T(cosθi)`
//! (`nonlinear`: `Kd / (1 − Kd Ri)`), where `T(μ)` is the rough coating's directional
//! transmittance and `Ri` its hemispherical internal reflectance. Both are computed once per
//! material ([`RoughPlasticTable`]) exactly as Mitsuba's `parameters_changed` does: 64 values
//! of `T` at `μ = j / 63` by 32×32-point Gauss–Legendre quadrature over the visible normals,
//! and `Ri` as twice the mean of `μ r(μ)` (128×128 points, `r` the reflectance seen from
//! inside); `T` is interpolated linearly in `μ`. `sample` picks the specular lobe with
//! probability `(1 − T(cosθo)) w_s` against `T(cosθo) (1 − w_s)` (normalised), and returns the
//! mixture's pdf per steradian and weight `f_r cosθi / pdf`. One-sided.

use glam::Vec3A;

use super::bsdf::{BsdfSample, BsdfValue};
use super::diffuse::cosine_hemisphere;
use super::fresnel::fresnel_dielectric;
use super::microfacet::{Microfacet, gauss_legendre, reflect, refract};
use super::plastic::{internal_scattering, specular_probability, specular_sampling_weight};
use super::rough_conductor::half_vector;

/// Mitsuba's `MI_ROUGH_TRANSMITTANCE_RES`.
pub const TRANSMITTANCE_RES: usize = 64;

/// A rough coating's precomputed transmittance and internal reflectance.
#[derive(Clone, Debug, PartialEq)]
pub struct RoughPlasticTable {
    /// `T(μ_j)`, `μ_j = max(1e-6, j / 63)`.
    pub external_transmittance: [f32; TRANSMITTANCE_RES],
    /// `Ri = 2 mean_j(μ_j r(μ_j))` with `r` the reflectance from inside (index `1 / eta`).
    pub internal_reflectance: f32,
}

impl RoughPlasticTable {
    /// The tables of a coating of distribution `distribution` and relative index `eta`
    /// (Mitsuba's `eval_transmittance` and `eval_reflectance`, in f32 like Mitsuba).
    pub fn new(distribution: &Microfacet, eta: f32) -> RoughPlasticTable {
        let mut external_transmittance = [0.0; TRANSMITTANCE_RES];
        let mut internal = 0.0f32;
        let grid = |res: usize| {
            let (nodes, weights) = gauss_legendre(res);
            let mut out = Vec::with_capacity(res * res);
            for (y, wy) in nodes.iter().zip(&weights) {
                for (x, wx) in nodes.iter().zip(&weights) {
                    let u = (*x as f32 * 0.5 + 0.5, *y as f32 * 0.5 + 0.5);
                    out.push((u, (*wx as f32) * (*wy as f32)));
                }
            }
            out
        };
        let t_grid = grid(if eta > 1.0 { 32 } else { 128 });
        let r_grid = grid(if 1.0 / eta > 1.0 { 32 } else { 128 });
        for (j, t) in external_transmittance.iter_mut().enumerate() {
            let mu = (j as f32 / (TRANSMITTANCE_RES - 1) as f32).max(1e-6);
            let wi = Vec3A::new((1.0 - mu * mu).sqrt(), 0.0, mu);
            let mut sum = 0.0f32;
            for &(u, w) in &t_grid {
                let (wm, _) = distribution.sample(wi, u);
                let (f, cos_t, _, eta_ti) = fresnel_dielectric(wi.dot(wm), eta);
                let wo = refract(wi, wm, cos_t, eta_ti);
                if wo.z * wi.z < 0.0 {
                    sum += distribution.g1(wo, wm) * (1.0 - f) * w * 0.25;
                }
            }
            *t = sum;
            let mut sum = 0.0f32;
            for &(u, w) in &r_grid {
                let (wm, _) = distribution.sample(wi, u);
                let wo = reflect(wi, wm);
                if wo.z > 0.0 {
                    let f = fresnel_dielectric(wi.dot(wm), 1.0 / eta).0;
                    sum += distribution.g1(wo, wm) * f * w * 0.25;
                }
            }
            internal += sum * mu;
        }
        RoughPlasticTable {
            external_transmittance,
            internal_reflectance: 2.0 * internal / TRANSMITTANCE_RES as f32,
        }
    }

    /// `T(μ)` by linear interpolation (Mitsuba's `lerp_gather`).
    #[inline]
    pub fn transmittance(&self, mu: f32) -> f32 {
        let x = mu * (TRANSMITTANCE_RES - 1) as f32;
        let i = (x.max(0.0) as usize).min(TRANSMITTANCE_RES - 2);
        let t = &self.external_transmittance;
        t[i] + (t[i + 1] - t[i]) * (x - i as f32)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct RoughPlastic<'a> {
    /// `Kd` divided by the internal-scattering factor.
    pub diffuse: Vec3A,
    /// `specular_reflectance`.
    pub ks: Vec3A,
    pub eta: f32,
    pub specular_sampling_weight: f32,
    pub distribution: Microfacet,
    pub table: &'a RoughPlasticTable,
}

impl<'a> RoughPlastic<'a> {
    pub fn new(
        kd: Vec3A,
        ks: Vec3A,
        eta: f32,
        nonlinear: bool,
        distribution: Microfacet,
        table: &'a RoughPlasticTable,
    ) -> RoughPlastic<'a> {
        RoughPlastic {
            diffuse: internal_scattering(kd, table.internal_reflectance, nonlinear),
            ks,
            eta,
            specular_sampling_weight: specular_sampling_weight(kd, ks),
            distribution,
            table,
        }
    }

    #[inline(never)]
    pub fn f(&self, wo: Vec3A, wi: Vec3A) -> BsdfValue {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return BsdfValue::ZERO;
        }
        let mut colour = Vec3A::ZERO;
        if let Some(wm) = half_vector(wo, wi) {
            let d = self.distribution.d(wm);
            if d > 0.0 {
                let f = fresnel_dielectric(wo.dot(wm), self.eta).0;
                let g = self.distribution.g1(wo, wm) * self.distribution.g1(wi, wm);
                colour = self.ks * (f * d * g / (4.0 * wo.z * wi.z));
            }
        }
        let (to, ti) = (
            self.table.transmittance(wo.z),
            self.table.transmittance(wi.z),
        );
        colour += self.diffuse * (std::f32::consts::FRAC_1_PI * to * ti / (self.eta * self.eta));
        BsdfValue { colour, scale: 1.0 }
    }

    /// The mixture's density: `P_s D(wm) G1(wo, wm) / (4 cosθo) + (1 − P_s) cosθi / π`.
    #[inline(never)]
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        let p_specular = self.p_specular(wo);
        let specular = match half_vector(wo, wi) {
            Some(wm) => self.distribution.d(wm) * self.distribution.g1(wo, wm) / (4.0 * wo.z),
            None => 0.0,
        };
        p_specular * specular + (1.0 - p_specular) * wi.z * std::f32::consts::FRAC_1_PI
    }

    #[inline]
    fn p_specular(&self, wo: Vec3A) -> f32 {
        let to = self.table.transmittance(wo.z);
        specular_probability(1.0 - to, self.specular_sampling_weight)
    }

    #[inline(never)]
    pub fn sample(&self, wo: Vec3A, uc: f32, u: (f32, f32)) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        let wi = if uc < self.p_specular(wo) {
            reflect(wo, self.distribution.sample(wo, u).0)
        } else {
            cosine_hemisphere(u)
        };
        let pdf = self.pdf(wo, wi);
        if !(pdf > 0.0) {
            return None;
        }
        Some(BsdfSample {
            wi,
            weight: self.f(wo, wi).colour * (wi.z / pdf),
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
    use tessera_scene::MicrofacetDistribution;

    const ETA: f32 = 1.49 / 1.000277;

    /// Research 34 §6a: Mitsuba 3.9.1's own tables, backed out of its `eval`.
    const BECKMANN_01: [f32; 64] = [
        0.370130, 0.392376, 0.415707, 0.440008, 0.465129, 0.490874, 0.517014, 0.543294, 0.569447,
        0.595213, 0.620349, 0.644650, 0.667946, 0.690115, 0.711078, 0.730797, 0.749265, 0.766501,
        0.782544, 0.797440, 0.811249, 0.824029, 0.835844, 0.846756, 0.856826, 0.866109, 0.874662,
        0.882537, 0.889782, 0.896444, 0.902565, 0.908187, 0.913347, 0.918078, 0.922411, 0.926380,
        0.930011, 0.933328, 0.936357, 0.939118, 0.941632, 0.943920, 0.945997, 0.947878, 0.949580,
        0.951118, 0.952503, 0.953746, 0.954859, 0.955852, 0.956735, 0.957516, 0.958203, 0.958803,
        0.959323, 0.959770, 0.960150, 0.960467, 0.960728, 0.960936, 0.961096, 0.961211, 0.961286,
        0.961325,
    ];
    const GGX_03: [f32; 64] = [
        0.636038, 0.651055, 0.664932, 0.677828, 0.689882, 0.701215, 0.711932, 0.722121, 0.731856,
        0.741198, 0.750196, 0.758887, 0.767302, 0.775460, 0.783381, 0.791073, 0.798546, 0.805804,
        0.812850, 0.819688, 0.826317, 0.832737, 0.838951, 0.844957, 0.850758, 0.856354, 0.861748,
        0.866940, 0.871933, 0.876731, 0.881336, 0.885752, 0.889984, 0.894035, 0.897911, 0.901614,
        0.905153, 0.908527, 0.911747, 0.914816, 0.917736, 0.920517, 0.923161, 0.925673, 0.928059,
        0.930324, 0.932472, 0.934507, 0.936436, 0.938259, 0.939982, 0.941611, 0.943147, 0.944594,
        0.945956, 0.947234, 0.948432, 0.949552, 0.950595, 0.951559, 0.952444, 0.953243, 0.953951,
        0.954541,
    ];

    #[test]
    fn the_tables_are_mitsubas() {
        for (dist, alpha, t, ri) in [
            (MicrofacetDistribution::Beckmann, 0.1, BECKMANN_01, 0.574662),
            (MicrofacetDistribution::Ggx, 0.3, GGX_03, 0.408760),
        ] {
            let table = RoughPlasticTable::new(&Microfacet::isotropic(dist, alpha), ETA);
            for (j, (a, b)) in table.external_transmittance.iter().zip(t).enumerate() {
                assert!((a - b).abs() < 2e-5, "{dist:?} T[{j}] {a} vs {b}");
            }
            let r = table.internal_reflectance;
            assert!((r - ri).abs() < 2e-5, "{dist:?} Ri {r} vs {ri}");
        }
    }

    fn check_eval(b: &RoughPlastic, rows: &[EvalRow]) {
        vectors::check_eval(rows, |wo, wi| b.f(wo, wi), |wo, wi| b.pdf(wo, wi));
    }

    fn check_sample(b: &RoughPlastic, rows: &[([f32; 3], f32, [f32; 3], f32, [f32; 3])]) {
        for &(wo, uc, wi, pdf, weight) in rows {
            let s = b.sample(Vec3A::from(wo), uc, (0.3, 0.7)).unwrap();
            vectors::check_sample(&s, wi, pdf, weight, 2e-4, 1e-3);
        }
    }

    #[test]
    fn mitsuba_vectors_default_beckmann() {
        let distribution = Microfacet::isotropic(MicrofacetDistribution::Beckmann, 0.1);
        let table = RoughPlasticTable::new(&distribution, ETA);
        let b = RoughPlastic::new(
            Vec3A::splat(0.5),
            Vec3A::ONE,
            ETA,
            false,
            distribution,
            &table,
        );
        check_eval(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.5, 6.123234e-17, 0.8660254],
                    [0.5036167; 3],
                    0.9683276,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.6330222, 0.1116189, 0.7660444],
                    [0.2445202; 3],
                    0.4603342,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.7071068, 8.659561e-17, 0.7071068],
                    [0.180733; 3],
                    0.3381868,
                ),
                (
                    [0.0, 0.0, 1.0],
                    [5.302876e-17, 0.8660254, 0.5],
                    [0.07382467; 3],
                    0.1473027,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    [-0.7424039, -0.5198368, 0.4226183],
                    [0.6421518; 3],
                    1.483822,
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
                    [-0.4294443, -0.06551196, 0.900714],
                    0.798188,
                    [0.5173575; 3],
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    0.9,
                    [-0.2828427, 0.2828427, 0.9165152],
                    0.2831846,
                    [0.5283413; 3],
                ),
            ],
        );
    }

    #[test]
    fn mitsuba_vectors_ggx() {
        let kd = Vec3A::new(0.8, 0.4, 0.1);
        let distribution = Microfacet::isotropic(MicrofacetDistribution::Ggx, 0.3);
        let table = RoughPlasticTable::new(&distribution, ETA);
        let b = RoughPlastic::new(kd, Vec3A::ONE, ETA, false, distribution, &table);
        check_eval(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.5, 6.123234e-17, 0.8660254],
                    [0.1910633, 0.1157376, 0.05924328],
                    0.3605401,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.6330222, 0.1116189, 0.7660444],
                    [0.1654079, 0.09946524, 0.05000828],
                    0.3098736,
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.7071068, 8.659561e-17, 0.7071068],
                    [0.1516566, 0.09128197, 0.04600099],
                    0.2840265,
                ),
                (
                    [0.0, 0.0, 1.0],
                    [5.302876e-17, 0.8660254, 0.5],
                    [0.08493787, 0.04381084, 0.01296558],
                    0.1504305,
                ),
                (
                    [0.8365163, 0.4829629, 0.258819],
                    [-0.7424039, -0.5198368, 0.4226183],
                    [0.3382661, 0.3098556, 0.2885476],
                    0.7574457,
                ),
            ],
        );
        check_sample(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    0.05,
                    [-0.5673875, 0.1495738, 0.8097523],
                    0.3251618,
                    [0.5357215, 0.3202708, 0.1586828],
                ),
                (
                    [0.5, 0.0, 0.8660254],
                    0.9,
                    [-0.2828427, 0.2828427, 0.9165152],
                    0.3185981,
                    [0.5668833, 0.3157051, 0.1273214],
                ),
            ],
        );
        let eta = 1.7 / 1.000277;
        let table = RoughPlasticTable::new(&distribution, eta);
        let b = RoughPlastic::new(kd, Vec3A::ONE, eta, true, distribution, &table);
        check_eval(
            &b,
            &[
                (
                    [0.5, 0.0, 0.8660254],
                    [-0.6330222, 0.1116189, 0.7660444],
                    [0.15232, 0.09230273, 0.06432294],
                    0.342358,
                ),
                (
                    [0.0, 0.0, 1.0],
                    [5.302876e-17, 0.8660254, 0.5],
                    [0.0640793, 0.02666847, 0.009227701],
                    0.1453316,
                ),
            ],
        );
    }

    #[test]
    fn a_black_rough_plastic_reflects_the_rough_coating_only() {
        // Kd 0, Ks 1: the albedo is the coating's rough reflectance, at most 1 − T(cosθo)
        // (what the coating does not let through), and close to it when smooth. Fixed 256²
        // midpoint grid; tolerance 2e-3 above, 1e-2 below (masking).
        let distribution = Microfacet::isotropic(MicrofacetDistribution::Ggx, 0.05);
        let table = RoughPlasticTable::new(&distribution, 1.5);
        let b = RoughPlastic::new(Vec3A::ZERO, Vec3A::ONE, 1.5, false, distribution, &table);
        for c in [0.3f32, 0.7, 1.0] {
            let wo = Vec3A::new((1.0 - c * c).sqrt(), 0.0, c);
            let m = 256;
            let mut albedo = 0.0f64;
            for k in 0..m * m {
                let u = (
                    ((k / m) as f32 + 0.5) / m as f32,
                    ((k % m) as f32 + 0.5) / m as f32,
                );
                if let Some(s) = b.sample(wo, 0.0, u) {
                    albedo += s.weight.x as f64 / (m * m) as f64;
                }
            }
            // Reflection plus transmission falls short of 1 by the masking loss only, which is
            // < 1e-2 at this roughness even at cosθo = 0.3.
            let bound = 1.0 - table.transmittance(c) as f64;
            assert!(
                albedo <= bound + 2e-3 && albedo > bound - 1e-2,
                "{c}: {albedo} vs {bound}"
            );
        }
    }
}
