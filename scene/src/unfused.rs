//! Vector arithmetic whose bits do not depend on the compile target. glam fuses some of its
//! products and sums into one rounding where it is compiled with `target_feature = "fma"`
//! (`Vec3A::cross` among them), so a build with `-C target-cpu=native` would give different
//! normals, frames and camera rays, and different images, than the generic build. Rust never
//! fuses `a * b − c` on its own, so what is written here rounds each product, whatever the
//! target.

use glam::Vec3A;

/// `a × b`, each component `a_i b_j − a_j b_i` with both products rounded: the bits of glam's
/// `Vec3A::cross` without FMA, on every target.
#[inline]
pub fn cross(a: Vec3A, b: Vec3A) -> Vec3A {
    Vec3A::new(
        a.y * b.z - a.z * b.y,
        a.z * b.x - a.x * b.z,
        a.x * b.y - a.y * b.x,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3a;

    #[test]
    fn cross_rounds_both_products() {
        // Vectors whose every component differs by an ulp or more when the second product is
        // fused (`fl(p q) − r s` with `r s` exact, as glam's FMA path computes it) from the
        // unfused `fl(fl(p q) − fl(r s))`: the emulated fused values differ, and `cross`
        // gives the unfused ones.
        let v =
            |x: u32, y: u32, z: u32| vec3a(f32::from_bits(x), f32::from_bits(y), f32::from_bits(z));
        let a = v(0x3f2e_8064, 0xbfd1_0ee9, 0xbfc5_1149);
        let b = v(0x3fc5_2698, 0xbfeb_8209, 0xbf85_4ec7);
        let unfused = |p: f32, q: f32, r: f32, s: f32| {
            let (pq, rs) = (std::hint::black_box(p * q), std::hint::black_box(r * s));
            pq - rs
        };
        let fused = |p: f32, q: f32, r: f32, s: f32| ((p * q) as f64 - r as f64 * s as f64) as f32;
        let c = cross(a, b);
        for (got, (p, q, r, s)) in [
            (c.x, (a.y, b.z, a.z, b.y)),
            (c.y, (a.z, b.x, a.x, b.z)),
            (c.z, (a.x, b.y, a.y, b.x)),
        ] {
            assert_ne!(
                unfused(p, q, r, s),
                fused(p, q, r, s),
                "the case tells them apart"
            );
            assert_eq!(got.to_bits(), unfused(p, q, r, s).to_bits());
        }
        // And it is the cross product: orthogonal to both, right-handed.
        assert_eq!(cross(Vec3A::X, Vec3A::Y), Vec3A::Z);
        assert_eq!(cross(Vec3A::Y, Vec3A::Z), Vec3A::X);
        assert_eq!(cross(Vec3A::Z, Vec3A::X), Vec3A::Y);
    }
}
