//! A point light and a spot light (Mitsuba's `point` and `spot`): all of their light leaves one
//! position `x_l`, with intensity `I` (W/sr) in every direction or, for a spot, scaled by a
//! falloff in the angle `θ` from its axis: 1 within the beam width, linear in `θ` down to 0 at
//! the cutoff angle, 0 beyond (Mitsuba 3's `src/emitters/spot.cpp`, `falloff_curve`). A point
//! `p` at distance `d` receives the irradiance `I falloff(θ) / d²` from the one direction
//! towards it: a delta light, sampled with probability 1 and reached by no BSDF sample.

use std::f32::consts::PI;

use glam::Vec3A;

/// A spot light's cone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cone {
    /// Unit axis along which it shines.
    pub axis: Vec3A,
    /// Half angles, radians: full intensity up to `beam`, none beyond `cutoff` (`beam ≤ cutoff`).
    pub beam: f32,
    pub cutoff: f32,
}

#[derive(Clone, Debug, PartialEq)]
pub struct PointLight {
    pub position: Vec3A,
    /// Intensity, W/sr.
    pub intensity: Vec3A,
    pub cone: Option<Cone>,
}

/// The light a point light sends towards a point.
#[derive(Clone, Copy, Debug)]
pub struct PointSample {
    /// Unit direction from the point towards the light.
    pub wi: Vec3A,
    pub distance: f32,
    /// Irradiance on a surface facing the light: `I falloff / d²`.
    pub irradiance: Vec3A,
}

impl PointLight {
    /// The falloff of the intensity towards unit direction `w` (from the light).
    #[inline]
    pub fn falloff(&self, w: Vec3A) -> f32 {
        let Some(c) = self.cone else {
            return 1.0;
        };
        let cos_theta = w.dot(c.axis).clamp(-1.0, 1.0);
        let theta = libm::acosf(cos_theta);
        if theta <= c.beam {
            1.0
        } else if theta >= c.cutoff {
            0.0
        } else {
            (c.cutoff - theta) / (c.cutoff - c.beam)
        }
    }

    /// The light arriving at `p`; `None` if `p` is at the light or outside its cone.
    #[inline]
    pub fn sample(&self, p: Vec3A) -> Option<PointSample> {
        let to_light = self.position - p;
        let d2 = to_light.length_squared();
        if !(d2 > 0.0) {
            return None;
        }
        let distance = d2.sqrt();
        let wi = to_light / distance;
        let falloff = self.falloff(-wi);
        if !(falloff > 0.0) {
            return None;
        }
        Some(PointSample {
            wi,
            distance,
            irradiance: self.intensity * (falloff / d2),
        })
    }

    /// Its power, the mean of the channels: `4π I` for a point, `2π (1 − cos cutoff) I`, an
    /// upper bound, for a spot (any positive share is unbiased; this is for the `power`
    /// light sampler).
    pub fn power(&self) -> f32 {
        let solid_angle = match self.cone {
            None => 4.0 * PI,
            Some(c) => 2.0 * PI * (1.0 - c.cutoff.cos()),
        };
        solid_angle * (self.intensity.x + self.intensity.y + self.intensity.z) / 3.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn irradiance_falls_with_the_square_of_distance_and_the_spot_cone() {
        let point = PointLight {
            position: Vec3A::new(0.0, 2.0, 0.0),
            intensity: Vec3A::splat(8.0),
            cone: None,
        };
        let s = point.sample(Vec3A::ZERO).unwrap();
        assert_eq!(s.wi, Vec3A::Y);
        assert_eq!(s.distance, 2.0);
        assert_eq!(s.irradiance, Vec3A::splat(2.0));
        assert!(point.sample(point.position).is_none());
        let spot = PointLight {
            cone: Some(Cone {
                axis: -Vec3A::Y,
                beam: 15f32.to_radians(),
                cutoff: 20f32.to_radians(),
            }),
            ..point
        };
        assert_eq!(
            spot.sample(Vec3A::ZERO).unwrap().irradiance,
            Vec3A::splat(2.0)
        );
        // 17.5° off the axis: half way between beam and cutoff.
        let off = Vec3A::new(2.0 * 17.5f32.to_radians().tan(), 0.0, 0.0);
        let f = spot.falloff((off - spot.position).normalize());
        assert!((f - 0.5).abs() < 1e-4, "{f}");
        assert!(
            spot.sample(Vec3A::new(2.0, 0.0, 0.0)).is_none(),
            "outside the cone"
        );
        assert!((point.power() - 4.0 * PI * 8.0).abs() < 1e-3);
    }
}
