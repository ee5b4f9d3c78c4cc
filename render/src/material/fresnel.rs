//! Fresnel reflectances in Mitsuba 3's forms (its `include/mitsuba/render/fresnel.h`): the
//! unpolarised dielectric reflectance with the refracted cosine, the exact conductor
//! reflectance of a complex index of refraction, and the fitted hemispherical (diffuse)
//! reflectance of a dielectric boundary. The new models (`conductor.rs` … `thin_dielectric.rs`)
//! use these; the older ones keep [`super::fresnel`].

use glam::Vec3A;

/// Mitsuba's `fresnel(cos_theta_i, eta)`: the unpolarised reflectance of a dielectric interface
/// of relative index `eta` (inside over outside) for light arriving at `cos_i` (negative: from
/// inside, and `eta` is inverted), with the refracted direction's cosine (sign opposite to
/// `cos_i`; 0 under total internal reflection, where the reflectance is 1), `eta_it` (the
/// index ratio across the interface as seen from `cos_i`'s side) and `eta_ti = 1 / eta_it`.
#[inline]
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> (f32, f32, f32, f32) {
    let outside = cos_i >= 0.0;
    let eta_it = if outside { eta } else { 1.0 / eta };
    let eta_ti = if outside { 1.0 / eta } else { eta };
    let cos_t_sqr = 1.0 - (1.0 - cos_i * cos_i) * (eta_ti * eta_ti);
    let cos_i_abs = cos_i.abs();
    let cos_t_abs = cos_t_sqr.max(0.0).sqrt();
    let index_matched = eta == 1.0;
    let a_s = (cos_i_abs - eta_it * cos_t_abs) / (cos_i_abs + eta_it * cos_t_abs);
    let a_p = (cos_t_abs - eta_it * cos_i_abs) / (cos_t_abs + eta_it * cos_i_abs);
    let r = if index_matched {
        0.0
    } else if cos_i_abs == 0.0 {
        1.0
    } else {
        0.5 * (a_s * a_s + a_p * a_p)
    };
    let cos_t = if cos_i >= 0.0 { -cos_t_abs } else { cos_t_abs };
    (r, cos_t, eta_it, eta_ti)
}

/// Mitsuba's `fresnel_conductor(cos_theta_i, eta + i k)` for one channel: the exact
/// unpolarised reflectance of a conductor for light arriving at `cos_i` (> 0).
#[inline]
pub fn fresnel_conductor_1(cos_i: f32, eta: f32, k: f32) -> f32 {
    let c2 = cos_i * cos_i;
    let s2 = 1.0 - c2;
    let s4 = s2 * s2;
    let t1 = eta * eta - k * k - s2;
    let a2pb2 = (t1 * t1 + 4.0 * k * k * eta * eta).max(0.0).sqrt();
    let a = (0.5 * (a2pb2 + t1)).max(0.0).sqrt();
    let term1 = a2pb2 + c2;
    let term2 = 2.0 * cos_i * a;
    let rs = (term1 - term2) / (term1 + term2);
    let term3 = a2pb2 * c2 + s4;
    let term4 = term2 * s2;
    let rp = rs * (term3 - term4) / (term3 + term4);
    0.5 * (rs + rp)
}

/// [`fresnel_conductor_1`] per RGB channel.
#[inline]
pub fn fresnel_conductor(cos_i: f32, eta: Vec3A, k: Vec3A) -> Vec3A {
    Vec3A::new(
        fresnel_conductor_1(cos_i, eta.x, k.x),
        fresnel_conductor_1(cos_i, eta.y, k.y),
        fresnel_conductor_1(cos_i, eta.z, k.z),
    )
}

/// Mitsuba's `fresnel_diffuse_reflectance(eta)`: the dielectric reflectance averaged over the
/// cosine-weighted hemisphere, by Egan and Hilgeman's fit for `eta < 1` and d'Eon and Irving's
/// for `eta ≥ 1`.
#[inline]
pub fn fresnel_diffuse_reflectance(eta: f32) -> f32 {
    if eta < 1.0 {
        0.0636 / eta + (eta * (eta * -1.4399 + 0.7099) + 0.6681)
    } else {
        let x = 1.0 / eta;
        0.919317 + x * (-3.4793 + x * (6.75335 + x * (-7.80989 + x * (4.98554 + x * -1.36881))))
    }
}

/// The reflection of `w` through the normal (local frame): `(-x, -y, z)`.
#[inline]
pub fn mirror(w: Vec3A) -> Vec3A {
    Vec3A::new(-w.x, -w.y, w.z)
}

#[cfg(test)]
// Mitsuba's vectors as it prints them.
#[allow(clippy::excessive_precision, clippy::approx_constant)]
mod tests {
    use super::*;

    #[test]
    fn dielectric_fresnel_matches_the_older_function_and_mitsuba_special_cases() {
        for c in [0.05f32, 0.3, 0.7, 1.0] {
            for eta in [1.5f32, 1.0 / 1.5, 1.33] {
                let (r, cos_t, _, eta_ti) = fresnel_dielectric(c, eta);
                assert!(
                    (r - super::super::fresnel(c, eta)).abs() < 1e-5,
                    "{c} {eta}"
                );
                if r < 1.0 {
                    // Snell: sinθt = sinθi · eta_ti.
                    let st = (1.0 - cos_t * cos_t).sqrt();
                    assert!((st - (1.0 - c * c).sqrt() * eta_ti).abs() < 1e-5);
                    assert!(cos_t < 0.0);
                }
            }
        }
        assert_eq!(fresnel_dielectric(0.5, 1.0).0, 0.0);
        assert_eq!(fresnel_dielectric(0.0, 1.5).0, 1.0);
        // From inside: eta inverted.
        let (r, cos_t, eta_it, _) = fresnel_dielectric(-0.9, 1.5);
        assert!((r - super::super::fresnel(0.9, 1.0 / 1.5)).abs() < 1e-6);
        assert!(cos_t > 0.0 && (eta_it - 1.0 / 1.5).abs() < 1e-7);
    }

    #[test]
    fn conductor_fresnel_limits() {
        // eta = 0, k = 1 (Mitsuba's material "none"): a perfect mirror at every angle.
        for c in [0.01f32, 0.3, 0.8, 1.0] {
            assert!((fresnel_conductor_1(c, 0.0, 1.0) - 1.0).abs() < 1e-6);
        }
        // k = 0: the dielectric reflectance.
        for c in [0.2f32, 0.6, 1.0] {
            let d = super::super::fresnel(c, 1.5);
            assert!((fresnel_conductor_1(c, 1.5, 0.0) - d).abs() < 1e-5);
        }
        // Normal incidence: ((η−1)² + k²) / ((η+1)² + k²).
        let (eta, k) = (0.2f32, 3.9f32);
        let expect = ((eta - 1.0).powi(2) + k * k) / ((eta + 1.0).powi(2) + k * k);
        assert!((fresnel_conductor_1(1.0, eta, k) - expect).abs() < 1e-6);
    }

    #[test]
    fn diffuse_reflectance_fits_at_mitsuba_values() {
        // Research 34 §5: fdr_int = 0.590479 and fdr_ext = 0.090239 for eta 1.49 / 1.000277.
        let eta = 1.49f32 / 1.000277;
        assert!((fresnel_diffuse_reflectance(1.0 / eta) - 0.590479).abs() < 1e-5);
        assert!((fresnel_diffuse_reflectance(eta) - 0.090239).abs() < 1e-5);
    }
}
