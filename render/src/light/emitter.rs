//! An emitter: one emissive triangle, a uniform, one-sided, Lambertian area light. It samples a
//! point uniformly over its area, so the density of a point chosen after the emitter itself was
//! chosen with probability `pmf` is `pmf / A` per unit area (docs/estimator.md §3).

use glam::Vec3A;

use crate::geometry::Triangle;

#[derive(Clone, Debug)]
pub struct Emitter {
    /// The emitting triangle's index in the scene's mesh.
    pub triangle: u32,
    /// The emitting triangle itself (a copy, kept beside the emitter's other data).
    pub shape: Triangle,
    /// Emitted radiance.
    pub le: Vec3A,
    pub area: f32,
    /// Unit geometric normal: it emits on this side only.
    pub normal: Vec3A,
    pub centroid: Vec3A,
    /// Radius of a sphere around the centroid that holds the triangle.
    pub radius: f32,
    /// Flux `Φ = π · A · mean(Le)`.
    pub power: f32,
}

/// A point sampled on an emitter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmitterSample {
    /// Its barycentric weights on the emitting triangle.
    pub b: [f32; 3],
    pub p: Vec3A,
    /// A bound on the rounding error of each coordinate of `p`.
    pub p_error: Vec3A,
    /// Density of `p`, per unit area, including the probability of having chosen the emitter.
    pub pdf_area: f32,
}

impl Emitter {
    /// Triangle `triangle` (`shape`, unit normal `normal`) emitting radiance `le`.
    pub fn new(triangle: u32, shape: Triangle, normal: Vec3A, le: Vec3A) -> Emitter {
        let area = shape.area();
        let centroid = shape.centroid();
        let radius = shape
            .p
            .iter()
            .map(|v| (*v - centroid).length())
            .fold(0.0, f32::max);
        Emitter {
            triangle,
            shape,
            le,
            area,
            normal,
            centroid,
            radius,
            power: std::f32::consts::PI * area * (le.x + le.y + le.z) / 3.0,
        }
    }

    /// A uniform point on the emitter from `u` in [0,1)², the emitter having been chosen with
    /// probability `pmf`: density `pmf / A` per unit area.
    #[inline]
    pub fn sample(&self, pmf: f32, u: (f32, f32)) -> EmitterSample {
        let b = self.shape.uniform_barycentrics(u);
        let (p, p_error) = self.shape.point_with_error(b, 6);
        EmitterSample {
            b,
            p,
            p_error,
            pdf_area: pmf / self.area,
        }
    }

    /// Radiance leaving the emitter toward unit direction `w` (zero on its back side).
    #[inline]
    pub fn radiance(&self, w: Vec3A) -> Vec3A {
        if self.normal.dot(w) > 0.0 {
            self.le
        } else {
            Vec3A::ZERO
        }
    }
}
