//! The emitters without a surface, the other kind beside the triangles: at infinity, the
//! environment and the suns (a ray that escapes the scene finds their radiance), and the point
//! and spot lights, which no ray can find. Direct lighting samples one of them by a direction
//! (pdf per steradian, or a delta light's probability 1) and traces a shadow ray to infinity or
//! to the point.

use glam::Vec3A;
use tessera_job::EnvironmentSampling;

use super::environment::Environment;
use super::point::PointLight;
use super::sun::Sun;

/// One emitter without a surface (the name is the emitters at infinity's, the first kind).
#[derive(Clone, Debug)]
pub enum InfiniteLight {
    Environment(Environment),
    Sun(Sun),
    /// A point or spot light (a delta light at a finite distance).
    Point(PointLight),
}

/// A direction sampled towards an emitter at infinity.
#[derive(Clone, Copy, Debug)]
pub struct SkySample {
    pub wi: Vec3A,
    /// Radiance arriving along `-wi`; for a delta light, its irradiance.
    pub radiance: Vec3A,
    /// Per steradian, without the probability of having chosen the light; 1 for a delta light.
    pub pdf: f32,
    pub delta: bool,
    /// How far the light is along `wi` (infinite for an emitter at infinity).
    pub distance: f32,
}

impl InfiniteLight {
    #[inline]
    pub fn is_delta(&self) -> bool {
        match self {
            InfiniteLight::Sun(s) => s.is_delta(),
            InfiniteLight::Point(_) => true,
            InfiniteLight::Environment(_) => false,
        }
    }

    /// `L(ω)` arriving from unit direction `dir`; `camera`: for a camera ray (which may not
    /// see the environment).
    #[inline]
    pub fn radiance(&self, dir: Vec3A, camera: bool) -> Vec3A {
        match self {
            InfiniteLight::Environment(e) if camera && !e.visible => Vec3A::ZERO,
            InfiniteLight::Environment(e) => e.radiance(dir),
            InfiniteLight::Sun(s) => s.radiance(dir),
            InfiniteLight::Point(_) => Vec3A::ZERO,
        }
    }

    /// A direction from point `p` towards the light, from `u` in [0, 1)².
    #[inline]
    pub fn sample(
        &self,
        p: Vec3A,
        u: (f32, f32),
        sampling: EnvironmentSampling,
    ) -> Option<SkySample> {
        match self {
            InfiniteLight::Environment(e) => e.sample(u, sampling).map(|s| SkySample {
                wi: s.wi,
                radiance: s.radiance,
                pdf: s.pdf,
                delta: false,
                distance: f32::INFINITY,
            }),
            InfiniteLight::Point(light) => light.sample(p).map(|s| SkySample {
                wi: s.wi,
                radiance: s.irradiance,
                pdf: 1.0,
                delta: true,
                distance: s.distance,
            }),
            InfiniteLight::Sun(sun) => {
                let s = sun.sample(u);
                Some(SkySample {
                    wi: s.wi,
                    radiance: s.radiance,
                    pdf: s.pdf,
                    delta: sun.is_delta(),
                    distance: f32::INFINITY,
                })
            }
        }
    }

    /// [`radiance`](Self::radiance) and [`pdf`](Self::pdf) of `dir` at once (an environment map
    /// is looked up once for both).
    #[inline]
    pub fn radiance_and_pdf(
        &self,
        dir: Vec3A,
        camera: bool,
        sampling: EnvironmentSampling,
    ) -> (Vec3A, f32) {
        match self {
            InfiniteLight::Environment(e) if camera && !e.visible => (Vec3A::ZERO, 0.0),
            InfiniteLight::Environment(e) => e.radiance_and_pdf(dir, sampling),
            InfiniteLight::Sun(s) => (s.radiance(dir), s.pdf(dir)),
            InfiniteLight::Point(_) => (Vec3A::ZERO, 0.0),
        }
    }

    /// The density per steradian with which [`sample`](Self::sample) picks `dir`.
    #[inline]
    pub fn pdf(&self, dir: Vec3A, sampling: EnvironmentSampling) -> f32 {
        match self {
            InfiniteLight::Environment(e) => e.pdf(dir, sampling),
            InfiniteLight::Sun(s) => s.pdf(dir),
            InfiniteLight::Point(_) => 0.0,
        }
    }

    /// Its "power" for the `power` light sampler: the flux it sends through a disc of the
    /// scene's bounding radius `r` facing it, `π r² ∫ L dω` (a sun: `π r² E`; a point light:
    /// its whole flux), the mean of the three channels.
    pub fn power(&self, r: f32) -> f32 {
        let disc = std::f32::consts::PI * r * r;
        match self {
            InfiniteLight::Environment(e) => disc * e.integral(),
            InfiniteLight::Sun(s) => {
                disc * (s.irradiance.x + s.irradiance.y + s.irradiance.z) / 3.0
            }
            InfiniteLight::Point(p) => p.power(),
        }
    }
}

/// The scene's emitters at infinity: the environment first, if there is one, then the suns.
#[derive(Clone, Debug, Default)]
pub struct Sky {
    pub lights: Vec<InfiniteLight>,
    /// Radius of the scene's bounding sphere.
    pub radius: f32,
}

impl Sky {
    pub fn is_empty(&self) -> bool {
        self.lights.is_empty()
    }

    /// Bytes its maps hold.
    pub fn bytes(&self) -> usize {
        self.lights
            .iter()
            .map(|l| match l {
                InfiniteLight::Environment(e) => e.bytes(),
                InfiniteLight::Sun(_) | InfiniteLight::Point(_) => 0,
            })
            .sum()
    }
}
