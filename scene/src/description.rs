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

/// What an MTL material says, as far as tessera models it.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialDesc {
    pub name: String,
    /// `Kd`: Lambertian reflectance, each channel in [0, 1].
    pub kd: Vec3A,
    /// `Ke`: emitted radiance (≥ 0), one-sided, on the side of the counter-clockwise normal.
    pub ke: Vec3A,
}

impl MaterialDesc {
    pub fn is_emissive(&self) -> bool {
        self.ke.max_element() > 0.0
    }
}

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
}

impl Mesh {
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
    /// What the scene asks for that is not modelled, dropped or suspicious, in words.
    pub warnings: Vec<String>,
}

impl SceneDescription {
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
    let len = (b - a).cross(c - a).length();
    !(len > 0.0 && len.is_finite())
}
