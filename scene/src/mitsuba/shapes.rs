//! Mitsuba 3 shapes as triangles of the scene's one mesh: `obj`, `ply`, `serialized` (files),
//! and `rectangle`, `disk`, `cube`, `sphere` (built in), each placed by its `to_world`, with
//! `flip_normals` and `face_normals`. Texture coordinates are stored in tessera's convention
//! (v = 0 at an image's bottom row): Mitsuba's v is flipped.

use glam::{DMat4, DVec3, Vec3A};

use super::xml::Object;
use crate::description::{Mesh, NO_INDEX, is_degenerate};
use crate::error::SceneError;

/// A shape's triangles in its own space, before `to_world`.
#[derive(Default)]
pub struct Triangles {
    pub positions: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Per vertex (empty: none), Mitsuba's convention (v = 0 at the top row).
    pub uvs: Vec<[f32; 2]>,
    /// Per vertex (empty: none).
    pub normals: Vec<DVec3>,
}

/// Segments of a disk's rim and of a sphere's equator; the sphere has half as many rings.
const SEGMENTS: u32 = 256;

/// The triangles of a built-in shape, in its local space.
pub fn built_in(shape: &Object) -> Result<Option<Triangles>, SceneError> {
    let t = match shape.kind.as_str() {
        "rectangle" => Triangles {
            positions: vec![
                DVec3::new(-1.0, -1.0, 0.0),
                DVec3::new(1.0, -1.0, 0.0),
                DVec3::new(1.0, 1.0, 0.0),
                DVec3::new(-1.0, 1.0, 0.0),
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            uvs: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
            normals: vec![DVec3::Z; 4],
        },
        "disk" => disk(),
        "cube" => cube(),
        "sphere" => sphere(),
        _ => return Ok(None),
    };
    Ok(Some(t))
}

fn disk() -> Triangles {
    let mut t = Triangles::default();
    t.positions.push(DVec3::ZERO);
    t.uvs.push([0.0, 0.0]);
    for i in 0..=SEGMENTS {
        let phi = std::f64::consts::TAU * i as f64 / SEGMENTS as f64;
        t.positions.push(DVec3::new(phi.cos(), phi.sin(), 0.0));
        t.uvs.push([1.0, (i as f64 / SEGMENTS as f64) as f32]);
    }
    for i in 0..SEGMENTS {
        t.triangles.push([0, i + 1, i + 2]);
    }
    t.normals = vec![DVec3::Z; t.positions.len()];
    t
}

/// Mitsuba's cube: [−1, 1]³, four vertices a face with its outward normal and uvs.
fn cube() -> Triangles {
    let faces: [(DVec3, [[f64; 3]; 4]); 6] = [
        (
            -DVec3::Y,
            [
                [1., -1., -1.],
                [1., -1., 1.],
                [-1., -1., 1.],
                [-1., -1., -1.],
            ],
        ),
        (
            DVec3::Y,
            [[1., 1., -1.], [-1., 1., -1.], [-1., 1., 1.], [1., 1., 1.]],
        ),
        (
            DVec3::X,
            [[1., -1., -1.], [1., 1., -1.], [1., 1., 1.], [1., -1., 1.]],
        ),
        (
            DVec3::Z,
            [[1., -1., 1.], [1., 1., 1.], [-1., 1., 1.], [-1., -1., 1.]],
        ),
        (
            -DVec3::X,
            [
                [-1., -1., 1.],
                [-1., 1., 1.],
                [-1., 1., -1.],
                [-1., -1., -1.],
            ],
        ),
        (
            -DVec3::Z,
            [
                [1., 1., -1.],
                [1., -1., -1.],
                [-1., -1., -1.],
                [-1., 1., -1.],
            ],
        ),
    ];
    let uvs = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
    let mut t = Triangles::default();
    for (s, (n, corners)) in faces.iter().enumerate() {
        for (c, uv) in corners.iter().zip(uvs) {
            t.positions.push(DVec3::from_array(*c));
            t.normals.push(*n);
            t.uvs.push(uv);
        }
        let b = 4 * s as u32;
        t.triangles.push([b, b + 1, b + 2]);
        t.triangles.push([b + 3, b, b + 2]);
    }
    t
}

/// The unit sphere, tessellated: rings of constant θ (from +z), `SEGMENTS` around; vertex
/// normals are exact, so only the silhouette and the area differ from Mitsuba's analytic
/// sphere (by about 1e-4 of the radius).
fn sphere() -> Triangles {
    let rings = SEGMENTS / 2;
    let mut t = Triangles::default();
    for r in 0..=rings {
        let theta = std::f64::consts::PI * r as f64 / rings as f64;
        for s in 0..=SEGMENTS {
            let phi = std::f64::consts::TAU * s as f64 / SEGMENTS as f64;
            let p = DVec3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            );
            t.positions.push(p);
            t.normals.push(p);
            t.uvs.push([
                (s as f64 / SEGMENTS as f64) as f32,
                (r as f64 / rings as f64) as f32,
            ]);
        }
    }
    let row = SEGMENTS + 1;
    for r in 0..rings {
        for s in 0..SEGMENTS {
            let (a, b) = (r * row + s, r * row + s + 1);
            let (c, d) = (a + row, b + row);
            // Counter-clockwise seen from outside.
            if r > 0 {
                t.triangles.push([a, c, b]);
            }
            if r + 1 < rings {
                t.triangles.push([b, c, d]);
            }
        }
    }
    t
}

/// How many triangles a tessellated sphere has.
pub fn built_in_sphere_triangles() -> usize {
    sphere().triangles.len()
}

/// A sphere's `center` and `radius` as a transform before its `to_world`.
pub fn sphere_placement(shape: &Object) -> Result<DMat4, SceneError> {
    let center = shape.vector("center")?.unwrap_or(DVec3::ZERO);
    let radius = shape.float_or("radius", 1.0)?;
    if !(radius > 0.0) {
        return Err(shape
            .place_of("radius")
            .error(format!("sphere radius {radius} must be > 0")));
    }
    Ok(DMat4::from_translation(center) * DMat4::from_scale(DVec3::splat(radius)))
}

/// Append `t`, placed by `to_world`, to `mesh` with material `material`. `flip`: Mitsuba's
/// `flip_normals`; `face_normals`: drop the vertex normals. The winding is reversed where the
/// transform mirrors or `flip` is set, so the geometric normal stays on the side Mitsuba's is.
/// Returns the number of degenerate triangles dropped.
pub fn append(
    mesh: &mut Mesh,
    t: &Triangles,
    to_world: DMat4,
    flip: bool,
    face_normals: bool,
    material: u32,
) -> usize {
    let base = mesh.positions.len() as u32;
    let f32v = |v: DVec3| Vec3A::new(v.x as f32, v.y as f32, v.z as f32);
    mesh.positions.extend(
        t.positions
            .iter()
            .map(|&p| f32v(to_world.transform_point3(p))),
    );
    let normal_matrix = to_world.inverse().transpose();
    let mirrored = to_world.determinant() < 0.0;
    let reverse = mirrored != flip;
    let has_uv = !t.uvs.is_empty();
    let has_n = !t.normals.is_empty() && !face_normals;
    let uv_base = mesh.uvs.len() as u32;
    if has_uv {
        mesh.uvs.extend(t.uvs.iter().map(|&[u, v]| [u, 1.0 - v]));
    }
    let n_base = mesh.normals.len() as u32;
    // Vertex normals placed by the inverse transpose; a shape any of whose normals does not
    // survive (zero, or a transform that collapses an axis) shades with its faces' normals.
    let normals: Vec<Vec3A> = if has_n {
        t.normals
            .iter()
            .map(|&n| {
                let n = normal_matrix.transform_vector3(n).normalize_or_zero();
                let n = f32v(if flip { -n } else { n });
                if n.length() > 0.0 { n.normalize() } else { n }
            })
            .collect()
    } else {
        Vec::new()
    };
    let has_n = has_n && normals.iter().all(|n| n.is_finite() && n.length() > 0.5);
    if has_n {
        mesh.normals.extend(normals);
    }
    let mut dropped = 0;
    for &[a, b, c] in &t.triangles {
        let tri = if reverse { [a, c, b] } else { [a, b, c] };
        let vertices = tri.map(|i| mesh.positions[(base + i) as usize]);
        if is_degenerate(vertices) {
            dropped += 1;
            continue;
        }
        let k = mesh.triangles.len();
        mesh.triangles.push(tri.map(|i| base + i));
        mesh.material_of.push(material);
        if has_uv {
            fill_to(&mut mesh.uv_triangles, k);
            mesh.uv_triangles.push(tri.map(|i| uv_base + i));
        } else if !mesh.uv_triangles.is_empty() {
            mesh.uv_triangles.push([NO_INDEX; 3]);
        }
        if has_n {
            fill_to(&mut mesh.normal_triangles, k);
            mesh.normal_triangles.push(tri.map(|i| n_base + i));
        } else if !mesh.normal_triangles.is_empty() {
            mesh.normal_triangles.push([NO_INDEX; 3]);
        }
    }
    dropped
}

/// Pad a per-triangle index list with "none" up to triangle `k` (the first shape that has the
/// attribute starts the list).
fn fill_to(list: &mut Vec<[u32; 3]>, k: usize) {
    if list.len() < k {
        list.resize(k, [NO_INDEX; 3]);
    }
}

/// The triangles of an OBJ file as Mitsuba's `obj` reads it: every face, one material; `vt`
/// flipped (v ↦ 1 − v) unless `flip_tex_coords` is false.
pub fn obj(file: &str, text: &str, flip_tex_coords: bool) -> Result<Triangles, SceneError> {
    let mut mesh = Mesh::default();
    crate::obj::read(file, text, &|_| Some(0), &mut || 0, &mut mesh)?;
    Ok(from_mesh(&mesh, !flip_tex_coords))
}

/// Un-index a tessera mesh into per-vertex attributes (an OBJ's corners index positions,
/// uvs and normals separately). `flip_v`: turn tessera's v into Mitsuba's.
pub fn from_mesh(mesh: &Mesh, flip_v: bool) -> Triangles {
    let mut t = Triangles::default();
    let has_uv = !mesh.uv_triangles.is_empty();
    let has_n = !mesh.normal_triangles.is_empty();
    let mut corners: std::collections::HashMap<(u32, u32, u32), u32> = Default::default();
    for (k, tri) in mesh.triangles.iter().enumerate() {
        let uvs = if has_uv {
            mesh.uv_triangles[k]
        } else {
            [NO_INDEX; 3]
        };
        let ns = if has_n {
            mesh.normal_triangles[k]
        } else {
            [NO_INDEX; 3]
        };
        let mut out = [0u32; 3];
        for c in 0..3 {
            let key = (tri[c], uvs[c], ns[c]);
            out[c] = *corners.entry(key).or_insert_with(|| {
                t.positions.push(mesh.positions[tri[c] as usize].as_dvec3());
                t.uvs.push(if uvs[c] == NO_INDEX {
                    [0.0, 0.0]
                } else {
                    let [u, v] = mesh.uvs[uvs[c] as usize];
                    // tessera's reader keeps `vt` as written; Mitsuba's obj flips it.
                    [u, if flip_v { v } else { 1.0 - v }]
                });
                t.normals.push(if ns[c] == NO_INDEX {
                    DVec3::ZERO
                } else {
                    mesh.normals[ns[c] as usize].as_dvec3()
                });
                t.positions.len() as u32 - 1
            });
        }
        t.triangles.push(out);
    }
    if !has_uv {
        t.uvs.clear();
    }
    if !has_n {
        t.normals.clear();
    }
    t
}
