//! The pinhole look-at camera.
//!
//! `forward = normalize(target − eye)`, `right = normalize(forward × up)`, and the image's up is
//! `right × forward`. Column index grows along `right`, row index along `−up` (row 0 is the top).
//! Pixel (x, y) covers [x, x+1) × [y, y+1) of the film.

use glam::Vec3A;
use tessera_scene::CameraSpec;
use tessera_scene::unfused::cross;

#[derive(Clone, Debug)]
pub struct Camera {
    eye: Vec3A,
    forward: Vec3A,
    right: Vec3A,
    up: Vec3A,
    /// `tan(vfov / 2)`: half the film's height at unit distance.
    tan_half: f32,
    width: u32,
    height: u32,
    /// The image is mirrored left to right (a camera-to-world transform of negative
    /// determinant): columns grow along `−right`.
    mirror: bool,
}

impl Camera {
    /// `vfov_degrees` is the full vertical field of view. The caller checks that `target ≠ eye`,
    /// `up` is not parallel to the view direction and `0 < vfov < 180`.
    pub fn look_at(
        eye: Vec3A,
        target: Vec3A,
        up: Vec3A,
        vfov_degrees: f32,
        width: u32,
        height: u32,
    ) -> Camera {
        let forward = (target - eye).normalize();
        let right = cross(forward, up).normalize();
        let up = cross(right, forward);
        Camera {
            eye,
            forward,
            right,
            up,
            tan_half: libm::tanf(vfov_degrees.to_radians() * 0.5),
            width,
            height,
            mirror: false,
        }
    }

    /// The same camera, its image mirrored left to right if `mirror`.
    pub fn mirrored(self, mirror: bool) -> Camera {
        Camera { mirror, ..self }
    }

    /// The camera a scene file describes, for a film of `width × height` pixels.
    pub fn from_spec(spec: &CameraSpec, width: u32, height: u32) -> Camera {
        Camera::look_at(spec.eye, spec.target, spec.up, spec.vfov, width, height)
    }

    pub fn eye(&self) -> Vec3A {
        self.eye
    }

    /// The unit direction of the ray through film position (fx, fy) in pixels, (0, 0) being the
    /// top-left corner of the film.
    #[inline]
    pub fn direction(&self, fx: f32, fy: f32) -> Vec3A {
        let aspect = self.width as f32 / self.height as f32;
        let sx = (2.0 * fx / self.width as f32 - 1.0) * self.tan_half * aspect;
        let sx = if self.mirror { -sx } else { sx };
        let sy = (1.0 - 2.0 * fy / self.height as f32) * self.tan_half;
        (self.forward + self.right * sx + self.up * sy).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3a;

    #[test]
    fn right_is_forward_cross_up_and_row_zero_is_top() {
        let cam = Camera::look_at(
            vec3a(278.0, 273.0, -800.0),
            vec3a(278.0, 273.0, 0.0),
            vec3a(0.0, 1.0, 0.0),
            39.3077,
            256,
            256,
        );
        let centre = cam.direction(128.0, 128.0);
        assert!((centre - vec3a(0.0, 0.0, 1.0)).length() < 1e-6);
        // forward (+z) × up (+y) = −x: the image's right is −x, so +x (the red wall) is left.
        assert!(cam.direction(256.0, 128.0).x < 0.0);
        assert!(cam.direction(128.0, 0.0).y > 0.0, "row 0 looks up");
        // The top edge is at half the vertical field of view.
        let top = cam.direction(128.0, 0.0);
        let angle = top.dot(centre).acos().to_degrees();
        assert!((angle - 39.3077 / 2.0).abs() < 1e-3);
        // Mirrored, the image's right is +x.
        let mirrored = cam.clone().mirrored(true);
        assert!(mirrored.direction(256.0, 128.0).x > 0.0);
        assert_eq!(mirrored.direction(128.0, 0.0), cam.direction(128.0, 0.0));
    }
}
