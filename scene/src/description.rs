//! What a checked scene is made of: the camera, the film, the default settings, one indexed
//! triangle mesh, and what each material's statements say.

use glam::Vec3A;
use tessera_job::RenderSettings;

/// The pinhole look-at camera as the scene file gives it (checked: `target ≠ eye`, `up` not
/// parallel to the view direction, `0 < vfov < 180`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraSpec {
    pub eye: Vec3A,
    pub target: Vec3A,
    pub up: Vec3A,
    /// Full vertical field of view, degrees.
    pub vfov: f32,
}

/// How a material reflects (what its MTL statements or its Mitsuba BSDF ask for;
/// `scenes/README.md`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SurfaceModel {
    /// Lambertian: `Kd / π`.
    Diffuse,
    /// `Kd / π` plus `Ks` times a GGX microfacet lobe of roughness `alpha` (from `Ns`).
    Glossy { alpha: f32 },
    /// `Kd / π` plus a perfect mirror of colour `Ks`.
    Mirror,
    /// A smooth dielectric of index of refraction `eta` (`Ni`) inside the front face: Fresnel
    /// reflection and refraction, the transmitted light filtered by `Tf` at each crossing.
    Dielectric { eta: f32 },
    /// A conductor (Mitsuba's `conductor`, or `roughconductor` when `roughness` is given): the
    /// Fresnel reflectance of the complex index of refraction `eta + i k` (relative to the
    /// outside, per RGB channel), times `Ks` (`specular_reflectance`).
    Conductor {
        eta: Vec3A,
        k: Vec3A,
        roughness: Option<Roughness>,
    },
    /// Mitsuba's `plastic` (smooth coating) or `roughplastic` (`roughness` given): a diffuse
    /// base of reflectance `Kd` under a dielectric coating of relative index `eta`, the
    /// coating's specular reflection scaled by `Ks`; `nonlinear` is Mitsuba's parameter of
    /// that name (the base's internal scattering changes its colour).
    Plastic {
        eta: f32,
        nonlinear: bool,
        roughness: Option<Roughness>,
    },
    /// Mitsuba's `roughdielectric`: a rough dielectric interface of relative index `eta`
    /// (inside the front face), its reflection scaled by `Ks` and its transmission by `Tf`.
    RoughDielectric { eta: f32, roughness: Roughness },
    /// Mitsuba's `thindielectric`: a thin slab of index `eta` (a window pane): reflection
    /// `R' = 2R / (1 + R)`, scaled by `Ks`, the rest passing straight through, scaled by `Tf`.
    ThinDielectric { eta: f32 },
}

/// Which microfacet distribution a rough model uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MicrofacetDistribution {
    Ggx,
    Beckmann,
}

/// A rough model's microfacets: the distribution and its roughness along the shading frame's
/// tangent (`alpha_u`) and bitangent (`alpha_v`), both > 0 (equal: isotropic).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Roughness {
    pub distribution: MicrofacetDistribution,
    pub alpha_u: f32,
    pub alpha_v: f32,
}

/// A texture map a material refers to.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureRef {
    /// Its path in the bundle.
    pub file: String,
    /// The MTL line that names it.
    pub line: usize,
    /// Colour (sRGB-encoded, decoded to linear) or data (`map_d`: read as it is).
    pub srgb: bool,
    /// `-s` and `-o`: the texture is looked up at `uv · scale + offset`.
    pub scale: [f32; 2],
    pub offset: [f32; 2],
    /// `-clamp on`: coordinates are clamped to [0, 1] instead of wrapping.
    pub clamp: bool,
    /// Options given but not modelled.
    pub ignored_options: Vec<String>,
    /// A pattern computed from the coordinates instead of an image (`file` is then empty).
    pub pattern: Option<Pattern>,
}

/// A texture computed from its (scaled and offset) coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pattern {
    /// Mitsuba's `checkerboard`: `color0` where the fractions of u and of Mitsuba's v (1 − v)
    /// are both below one half or both above, `color1` elsewhere; unfiltered.
    Checkerboard { color0: Vec3A, color1: Vec3A },
}

/// A material as tessera renders it: its MTL statements interpreted.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialDesc {
    pub name: String,
    pub model: SurfaceModel,
    /// Whether the back side reflects as the front does (every MTL material; Mitsuba's
    /// `twosided`). False: Mitsuba's one-sided BSDFs, whose back side reflects nothing.
    pub two_sided: bool,
    /// Diffuse reflectance; `map_kd`, where given, replaces it.
    pub kd: Vec3A,
    pub map_kd: Option<TextureRef>,
    /// Specular colour of the glossy lobe or the mirror; `map_ks`, where given, replaces it.
    pub ks: Vec3A,
    pub map_ks: Option<TextureRef>,
    /// Transmission filter of a dielectric, at each crossing.
    pub tf: Vec3A,
    /// `Ke`: emitted radiance (≥ 0), one-sided, on the side of the counter-clockwise normal.
    pub ke: Vec3A,
    /// Opacity of a cut-out (`d`, or `1 − Tr`), multiplied by `map_d` where given: the chance
    /// that a ray meeting the surface stops there.
    pub opacity: f32,
    pub map_d: Option<TextureRef>,
}

impl MaterialDesc {
    /// A Lambertian material of reflectance `kd` (for faces with no material).
    pub fn diffuse(name: &str, kd: Vec3A) -> MaterialDesc {
        MaterialDesc {
            name: name.to_string(),
            model: SurfaceModel::Diffuse,
            two_sided: true,
            kd,
            map_kd: None,
            ks: Vec3A::ZERO,
            map_ks: None,
            tf: Vec3A::ONE,
            ke: Vec3A::ZERO,
            opacity: 1.0,
            map_d: None,
        }
    }

    pub fn is_emissive(&self) -> bool {
        self.ke.max_element() > 0.0
    }

    /// Whether some rays pass through it (a cut-out).
    pub fn has_cutout(&self) -> bool {
        self.opacity < 1.0 || self.map_d.is_some()
    }

    /// Every texture it refers to.
    pub fn textures(&self) -> impl Iterator<Item = &TextureRef> {
        [&self.map_kd, &self.map_ks, &self.map_d]
            .into_iter()
            .flatten()
    }
}

/// An index meaning "none" in [`Mesh::uv_triangles`] and [`Mesh::normal_triangles`].
pub const NO_INDEX: u32 = u32::MAX;

/// Every mesh of the scene as one indexed triangle list. Degenerate (zero-area) triangles are
/// already dropped.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3A>,
    /// Each triangle's vertex indices into `positions`, in the order of the OBJ face
    /// (counter-clockwise seen from the side its geometric normal points to).
    pub triangles: Vec<[u32; 3]>,
    /// Each triangle's index into [`SceneDescription::materials`].
    pub material_of: Vec<u32>,
    /// Texture coordinates (`vt`).
    pub uvs: Vec<[f32; 2]>,
    /// Per triangle, its corners' indices into `uvs` ([`NO_INDEX`]: the face gave none). Empty
    /// when no face of the scene has texture coordinates.
    pub uv_triangles: Vec<[u32; 3]>,
    /// Unit shading normals (`vn`).
    pub normals: Vec<Vec3A>,
    /// Per triangle, its corners' indices into `normals` ([`NO_INDEX`]: none). Empty when no
    /// face of the scene has normals.
    pub normal_triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// The texture coordinates of triangle `t`'s corners, if its face gave them.
    #[inline]
    pub fn triangle_uvs(&self, t: usize) -> Option<[[f32; 2]; 3]> {
        let idx = self.uv_triangles.get(t)?;
        if idx[0] == NO_INDEX {
            return None;
        }
        Some(idx.map(|i| self.uvs[i as usize]))
    }

    /// The shading normals of triangle `t`'s corners, if its face gave them.
    #[inline]
    pub fn triangle_normals(&self, t: usize) -> Option<[Vec3A; 3]> {
        let idx = self.normal_triangles.get(t)?;
        if idx[0] == NO_INDEX {
            return None;
        }
        Some(idx.map(|i| self.normals[i as usize]))
    }

    /// The three vertices of triangle `t`.
    #[inline]
    pub fn vertices(&self, t: usize) -> [Vec3A; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }
}

/// A checked camera animation.
#[derive(Clone, Debug, PartialEq)]
pub struct Animation {
    /// The first and last frame, inclusive (`first ≤ last`).
    pub first: u32,
    pub last: u32,
    /// Keyframes by increasing frame; at least one. Every frame in `first..=last` gives a valid
    /// camera (checked when the scene loads).
    pub keys: Vec<(u32, CameraSpec)>,
}

impl Animation {
    /// The frames, in order.
    pub fn frames(&self) -> std::ops::RangeInclusive<u32> {
        self.first..=self.last
    }

    pub fn contains(&self, frame: u32) -> bool {
        self.frames().contains(&frame)
    }

    /// The camera at `frame`: a key's own values on its frame; between two keys each of eye,
    /// target, up and vfov interpolated linearly (in f64, rounded once to f32); before the
    /// first key and after the last, that key's.
    pub fn camera_at(&self, frame: u32) -> CameraSpec {
        let after = self.keys.partition_point(|(k, _)| *k <= frame);
        if after == 0 {
            return self.keys[0].1;
        }
        let (k0, c0) = self.keys[after - 1];
        if k0 == frame || after == self.keys.len() {
            return c0;
        }
        let (k1, c1) = self.keys[after];
        let t = (frame - k0) as f64 / (k1 - k0) as f64;
        let lerp = |a: f32, b: f32| (a as f64 * (1.0 - t) + b as f64 * t) as f32;
        let lerp3 = |a: Vec3A, b: Vec3A| Vec3A::new(lerp(a.x, b.x), lerp(a.y, b.y), lerp(a.z, b.z));
        CameraSpec {
            eye: lerp3(c0.eye, c1.eye),
            target: lerp3(c0.target, c1.target),
            up: lerp3(c0.up, c1.up),
            vfov: lerp(c0.vfov, c1.vfov),
        }
    }
}

/// A checked scene, as its files describe it.
#[derive(Clone, Debug)]
pub struct SceneDescription {
    pub name: String,
    pub camera: CameraSpec,
    pub width: u32,
    pub height: u32,
    /// The settings the scene file asks for; the command line may override them.
    pub settings: RenderSettings,
    pub mesh: Mesh,
    pub materials: Vec<MaterialDesc>,
    /// The `[environment]`: light arriving from every direction a ray escapes in.
    pub environment: Option<EnvironmentDesc>,
    /// The `[[sun]]`s: distant lights, each a cone of directions or one direction.
    pub suns: Vec<SunDesc>,
    /// Point and spot lights (Mitsuba's `point` and `spot`).
    pub points: Vec<PointLightDesc>,
    /// The `[animation]`: the frames and the camera of each (`camera` is its first frame's).
    pub animation: Option<Animation>,
    /// How a pixel's samples are spread about its centre.
    pub filter: PixelFilter,
    /// Camera rays pass through emissive surfaces (Mitsuba's `hide_emitters`; the environment
    /// has its own `visible`).
    pub hide_emitters: bool,
    /// The image is mirrored left to right (Mitsuba's camera-to-world transform of negative
    /// determinant).
    pub camera_mirrored: bool,
    /// What the scene asks for that is not modelled, dropped or suspicious, in words.
    pub warnings: Vec<String>,
}

/// Where the environment's radiance comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum EnvironmentRadiance {
    /// An equirectangular (latitude-longitude) map: OpenEXR or Radiance `.hdr`, linear RGB,
    /// oriented as Mitsuba 3's `envmap` (row 0 looks up, +y); its path in the bundle.
    Map { file: String },
    /// The same radiance from every direction.
    Constant(Vec3A),
}

/// The `[environment]` section, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvironmentDesc {
    pub radiance: EnvironmentRadiance,
    /// Multiplies the radiance (≥ 0).
    pub scale: f32,
    /// Degrees about +y applied to the map (Mitsuba's `to_world = rotate([0, 1, 0], angle)`).
    pub rotate_y: f32,
    /// Whether camera rays that escape see it (it lights the scene either way).
    pub visible: bool,
}

/// One `[[sun]]`, checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunDesc {
    /// Unit direction towards the sun.
    pub direction: Vec3A,
    /// Irradiance on a surface facing the sun (W/m², ≥ 0).
    pub irradiance: Vec3A,
    /// Apparent diameter, degrees, in `[0, 180)`; 0 is a delta (single-direction) light.
    pub angle: f32,
}

/// A point light, or with a cone a spot light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointLightDesc {
    pub position: Vec3A,
    /// Intensity, W/sr (≥ 0).
    pub intensity: Vec3A,
    pub spot: Option<SpotDesc>,
}

/// A spot light's cone: full intensity within `beam_width` of the axis, falling linearly in
/// the angle to none at `cutoff_angle` (degrees, `0 < beam_width ≤ cutoff_angle < 180`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpotDesc {
    /// Unit direction it shines along.
    pub axis: Vec3A,
    pub beam_width: f32,
    pub cutoff_angle: f32,
}

impl SceneDescription {
    /// Whether anything emits: an emissive material, the environment, a sun or a point light.
    pub fn has_light(&self) -> bool {
        self.environment.is_some()
            || !self.suns.is_empty()
            || !self.points.is_empty()
            || self.materials.iter().any(MaterialDesc::is_emissive)
    }

    /// The camera of `frame` (`None`: the still camera; a still scene has only that one).
    pub fn camera_at(&self, frame: Option<u32>) -> CameraSpec {
        match (&self.animation, frame) {
            (Some(a), Some(f)) => a.camera_at(f),
            _ => self.camera,
        }
    }

    pub fn pixel_count(&self) -> u64 {
        self.width as u64 * self.height as u64
    }

    pub fn material(&self, triangle: usize) -> &MaterialDesc {
        &self.materials[self.mesh.material_of[triangle] as usize]
    }
}

/// Whether a triangle has no area in single precision: its edge cross product `(b − a) ×
/// (c − a)` has zero or non-finite length. The same arithmetic as the renderer's geometric
/// normal, so every triangle kept has one.
pub fn is_degenerate([a, b, c]: [Vec3A; 3]) -> bool {
    let len = crate::unfused::cross(b - a, c - a).length();
    !(len > 0.0 && len.is_finite())
}

/// The pixel reconstruction filter, separable: a sample's offset from its pixel's centre is
/// drawn along each axis from the filter's profile (filter importance sampling), and the sample
/// counts for its own pixel only, so tiles stay independent.
#[derive(Clone, Debug, PartialEq)]
pub enum PixelFilter {
    /// A uniform position inside the pixel (tessera's own scenes; Mitsuba's `box`).
    Box,
    /// A profile of `radius` pixels given by its values on 31 equal steps of |x| in
    /// `[0, radius)` (zero beyond): Mitsuba's discretised filter (`eval_discretized`,
    /// include/mitsuba/core/rfilter.h), with which its CPU variants weigh their samples.
    Steps { radius: f32, values: [f32; 31] },
}

impl PixelFilter {
    /// Mitsuba's `tent` of `radius`: `max(0, 1 − |x| / radius)`, discretised.
    pub fn tent(radius: f32) -> PixelFilter {
        PixelFilter::steps(radius, |x| (1.0 - x / radius as f64).max(0.0))
    }

    /// Mitsuba's `gaussian` of `stddev` (radius `4·stddev`): `exp(−x²/2σ²)` less its value at
    /// the radius, discretised.
    pub fn gaussian(stddev: f32) -> PixelFilter {
        let s = stddev as f64;
        let radius = 4.0 * s;
        let at = |x: f64| (-x * x / (2.0 * s * s)).exp();
        PixelFilter::steps((4.0 * stddev).max(1e-3), |x| (at(x) - at(radius)).max(0.0))
    }

    fn steps(radius: f32, eval: impl Fn(f64) -> f64) -> PixelFilter {
        let values = std::array::from_fn(|i| eval(radius as f64 * i as f64 / 31.0) as f32);
        PixelFilter::Steps { radius, values }
    }
}
