//! What every BSDF model shares: the local shading frame, a value of `f_r`, and a sampled
//! direction.

use glam::Vec3A;

/// An orthonormal shading frame: `n` the shading normal, `t` and `b` completing it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub t: Vec3A,
    pub b: Vec3A,
    pub n: Vec3A,
}

impl Frame {
    /// The frame about unit `n` (Duff et al. 2017's basis).
    #[inline]
    pub fn from_normal(n: Vec3A) -> Frame {
        let (t, b) = orthonormal_basis(n);
        Frame { t, b, n }
    }

    /// World direction → local coordinates (z along `n`).
    #[inline]
    pub fn to_local(&self, v: Vec3A) -> Vec3A {
        Vec3A::new(v.dot(self.t), v.dot(self.b), v.dot(self.n))
    }

    /// Local coordinates → world direction.
    #[inline]
    pub fn to_world(&self, v: Vec3A) -> Vec3A {
        self.t * v.x + self.b * v.y + self.n * v.z
    }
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

/// A value of `f_r`, factored as `colour · scale`: the estimator multiplies the scalar part
/// into its other scalar factors (the geometry term, 1/pdf) before the one spectral product,
/// so a lobe whose colour is constant (the Lambertian: `Kd` and 1/π) costs one vector
/// multiplication and rounds as few times as possible.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BsdfValue {
    pub colour: Vec3A,
    pub scale: f32,
}

impl BsdfValue {
    pub const ZERO: BsdfValue = BsdfValue {
        colour: Vec3A::ZERO,
        scale: 0.0,
    };

    #[inline]
    pub fn is_black(&self) -> bool {
        !(self.scale > 0.0) || self.colour.max_element() <= 0.0
    }

    /// `colour · scale` as one vector.
    #[inline]
    pub fn value(&self) -> Vec3A {
        self.colour * self.scale
    }
}

/// A direction sampled from a BSDF, in the local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BsdfSample {
    pub wi: Vec3A,
    /// `f_r(wo, wi) |cosθ_i| / pdf`, computed where it simplifies (the Lambertian's is `Kd`).
    pub weight: Vec3A,
    /// Density per steradian of `wi`; for a Dirac lobe (`delta`), the probability of having
    /// chosen it.
    pub pdf: f32,
    /// From a Dirac lobe (a mirror, a refraction): no other strategy can sample it.
    pub delta: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_orthonormal_and_invert() {
        for n in [
            Vec3A::Z,
            -Vec3A::Z,
            Vec3A::X,
            Vec3A::new(0.2, 0.9, -0.3).normalize(),
        ] {
            let f = Frame::from_normal(n);
            assert!(
                f.t.dot(n).abs() < 1e-6 && f.b.dot(n).abs() < 1e-6 && f.t.dot(f.b).abs() < 1e-6
            );
            assert!((f.t.length() - 1.0).abs() < 1e-6 && (f.b.length() - 1.0).abs() < 1e-6);
            let v = Vec3A::new(0.3, -0.5, 0.8).normalize();
            assert!((f.to_world(f.to_local(v)) - v).length() < 1e-6);
            assert!((f.to_local(n) - Vec3A::Z).length() < 1e-6);
        }
    }
}
