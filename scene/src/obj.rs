//! Wavefront OBJ geometry, read line by line straight into the scene's [`Mesh`]: positions
//! (`v`), texture coordinates (`vt`), normals (`vn`), faces (`f`, fan-triangulated) and their
//! materials (`usemtl`). Every error names the file and the line. A face's texture coordinates
//! and normals are used only if all its corners give them.

use std::collections::HashMap;

use glam::Vec3A;

use crate::description::{Mesh, NO_INDEX, is_degenerate};
use crate::error::SceneError;

/// What reading one OBJ found, beside the mesh it filled.
#[derive(Debug, Default)]
pub(crate) struct ObjCounts {
    pub degenerate: usize,
    /// Faces some of whose corners give texture coordinates (or normals) and others not.
    pub partial_uvs: usize,
    pub partial_normals: usize,
    /// Free-form and other statements not modelled, by keyword: (count, first line).
    pub unsupported: Vec<(String, usize, usize)>,
    /// `usemtl` names with no such material: (name, first line).
    pub unknown_materials: Vec<(String, usize)>,
    /// Faces before any `usemtl`.
    pub without_material: usize,
}

/// One corner of a face: position, texture coordinate and normal indices (0-based, already
/// resolved), [`NO_INDEX`] where absent.
#[derive(Clone, Copy)]
struct Corner {
    v: u32,
    vt: u32,
    vn: u32,
}

/// Resolve a 1-based or negative (relative) OBJ index against `count` elements defined so far.
fn resolve(word: &str, count: usize, what: &str) -> Result<u32, String> {
    let k: i64 = word
        .parse()
        .map_err(|_| format!("face {what} {word:?} is not an index"))?;
    let n = count as i64;
    if k == 0 || k > n || k < -n {
        return Err(format!(
            "face refers to {what} {k}, but {n} {what}s are defined before it"
        ));
    }
    Ok(if k > 0 { k - 1 } else { n + k } as u32)
}

/// The `/`-separated parts of a face corner (`v`, `v/vt`, `v//vn`, `v/vt/vn`): `str::split`
/// by bytes, without its general pattern search (faces are most of a big OBJ).
fn slash_separated(word: &str) -> impl Iterator<Item = &str> {
    let mut rest = Some(word);
    std::iter::from_fn(move || {
        let w = rest?;
        match w.bytes().position(|b| b == b'/') {
            Some(i) => {
                rest = Some(&w[i + 1..]);
                Some(&w[..i])
            }
            None => {
                rest = None;
                Some(w)
            }
        }
    })
}

fn finite(word: Option<&str>, axis: &str, what: &str) -> Result<f32, String> {
    let w = word.ok_or_else(|| format!("{what} has no {axis} coordinate"))?;
    let v: f32 = w
        .parse()
        .map_err(|_| format!("{what} {axis} coordinate {w:?} is not a number"))?;
    if !v.is_finite() {
        return Err(format!("{what} {axis} coordinate {w} is not finite"));
    }
    Ok(v)
}

/// Read the OBJ text of `file` into `mesh`. `material` maps a `usemtl` name to a material
/// index; faces with no (known) material get `default_material()`.
pub(crate) fn read(
    file: &str,
    text: &str,
    material: &dyn Fn(&str) -> Option<u32>,
    default_material: &mut dyn FnMut() -> u32,
    mesh: &mut Mesh,
) -> Result<ObjCounts, SceneError> {
    let mut counts = ObjCounts::default();
    // This file's elements are appended after those of earlier files.
    let (v0, vt0, vn0) = (mesh.positions.len(), mesh.uvs.len(), mesh.normals.len());
    let mut current: Option<u32> = None;
    let mut unsupported: HashMap<String, (usize, usize)> = HashMap::new();
    let mut corners: Vec<Corner> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let n = i + 1;
        let line = raw.trim_ascii();
        let mut words = line.split_ascii_whitespace();
        let Some(key) = words.next() else { continue };
        let at = |m: String| SceneError::at(file, n, m);
        match key {
            "v" => {
                let x = finite(words.next(), "x", "vertex").map_err(at)?;
                let y = finite(words.next(), "y", "vertex").map_err(at)?;
                let z = finite(words.next(), "z", "vertex").map_err(at)?;
                mesh.positions.push(Vec3A::new(x, y, z));
            }
            "vt" => {
                let u = finite(words.next(), "u", "texture coordinate").map_err(at)?;
                let v = match words.next() {
                    Some(w) => finite(Some(w), "v", "texture coordinate").map_err(at)?,
                    None => 0.0,
                };
                mesh.uvs.push([u, v]);
            }
            "vn" => {
                let x = finite(words.next(), "x", "normal").map_err(at)?;
                let y = finite(words.next(), "y", "normal").map_err(at)?;
                let z = finite(words.next(), "z", "normal").map_err(at)?;
                let nrm = Vec3A::new(x, y, z);
                let len = nrm.length();
                // A zero normal is kept as zero: faces using it shade with the geometric one.
                mesh.normals.push(if len > 0.0 && len.is_finite() {
                    nrm / len
                } else {
                    Vec3A::ZERO
                });
            }
            "f" => {
                corners.clear();
                for w in words {
                    let mut parts = slash_separated(w);
                    let v = resolve(
                        parts.next().unwrap_or(""),
                        mesh.positions.len() - v0,
                        "vertex",
                    )
                    .map_err(at)?
                        + v0 as u32;
                    let vt = match parts.next() {
                        Some(p) if !p.is_empty() => {
                            resolve(p, mesh.uvs.len() - vt0, "texture coordinate").map_err(at)?
                                + vt0 as u32
                        }
                        _ => NO_INDEX,
                    };
                    let vn = match parts.next() {
                        Some(p) if !p.is_empty() => {
                            resolve(p, mesh.normals.len() - vn0, "normal").map_err(at)? + vn0 as u32
                        }
                        _ => NO_INDEX,
                    };
                    corners.push(Corner { v, vt, vn });
                }
                if corners.len() < 3 {
                    return Err(at(format!(
                        "a face needs at least 3 vertices, this one has {}",
                        corners.len()
                    )));
                }
                let id = match current {
                    Some(id) => id,
                    None => {
                        counts.without_material += 1;
                        default_material()
                    }
                };
                let all_uvs = corners.iter().all(|c| c.vt != NO_INDEX);
                let any_uvs = corners.iter().any(|c| c.vt != NO_INDEX);
                let all_normals = corners.iter().all(|c| c.vn != NO_INDEX);
                let any_normals = corners.iter().any(|c| c.vn != NO_INDEX);
                counts.partial_uvs += (any_uvs && !all_uvs) as usize;
                counts.partial_normals += (any_normals && !all_normals) as usize;
                for k in 1..corners.len() - 1 {
                    let tri = [corners[0], corners[k], corners[k + 1]];
                    let t = tri.map(|c| c.v);
                    if is_degenerate(t.map(|i| mesh.positions[i as usize])) {
                        counts.degenerate += 1;
                        continue;
                    }
                    mesh.triangles.push(t);
                    mesh.material_of.push(id);
                    push_corner_indices(
                        &mut mesh.uv_triangles,
                        mesh.triangles.len(),
                        all_uvs.then(|| tri.map(|c| c.vt)),
                    );
                    push_corner_indices(
                        &mut mesh.normal_triangles,
                        mesh.triangles.len(),
                        all_normals.then(|| tri.map(|c| c.vn)),
                    );
                }
            }
            "usemtl" => {
                let name = line["usemtl".len()..].trim_ascii();
                current = Some(match material(name) {
                    Some(id) => id,
                    None => {
                        if !counts.unknown_materials.iter().any(|(m, _)| m == name) {
                            counts.unknown_materials.push((name.to_string(), n));
                        }
                        default_material()
                    }
                });
            }
            "mtllib" | "o" | "g" | "s" | "l" | "p" => {}
            k if k.starts_with('#') => {}
            k => {
                let e = unsupported.entry(k.to_string()).or_insert((0, n));
                e.0 += 1;
            }
        }
    }
    let mut unsupported: Vec<(String, usize, usize)> = unsupported
        .into_iter()
        .map(|(k, (count, line))| (k, count, line))
        .collect();
    unsupported.sort_by_key(|u| u.2);
    counts.unsupported = unsupported;
    Ok(counts)
}

/// Keep a per-triangle index list in step with the triangles: `None` adds a "none" entry
/// (the list stays empty while no triangle has any).
fn push_corner_indices(list: &mut Vec<[u32; 3]>, triangles: usize, corners: Option<[u32; 3]>) {
    match corners {
        Some(c) => {
            list.resize(triangles - 1, [NO_INDEX; 3]);
            list.push(c);
        }
        None if !list.is_empty() => list.push([NO_INDEX; 3]),
        None => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_str(text: &str) -> Result<(Mesh, ObjCounts), SceneError> {
        let mut mesh = Mesh::default();
        let named = |n: &str| (n == "red").then_some(7);
        let counts = read("a.obj", text, &named, &mut || 0, &mut mesh)?;
        Ok((mesh, counts))
    }

    #[test]
    fn corners_split_at_slashes_as_str_split_does() {
        for w in [
            "1", "1/2", "1//3", "1/2/3", "-1/-2/-3", "/", "//", "1/", "", "a/b/c/d",
        ] {
            assert_eq!(
                slash_separated(w).collect::<Vec<_>>(),
                w.split('/').collect::<Vec<_>>(),
                "{w:?}"
            );
        }
    }

    #[test]
    fn errors_name_the_line() {
        for (text, line, needle) in [
            ("v 0 0 0\nv 1 nan 0\n", 2, "not finite"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", 4, "vertex 4"),
            ("v 0 0 0\nv 1 0 x\n", 2, "not a number"),
            ("v 0 0\n", 1, "no z coordinate"),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/1 3/1\n",
                4,
                "texture coordinate 1",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//2 3//1\n",
                5,
                "normal 2",
            ),
            ("v 0 0 0\nv 1 0 0\nf 1 2\n", 3, "at least 3"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 0 2\n", 4, "vertex 0"),
        ] {
            let e = read_str(text).err().unwrap();
            assert_eq!(e.line, Some(line), "{text:?}: {e}");
            assert!(e.message.contains(needle), "{text:?}: {e}");
        }
    }

    #[test]
    fn faces_keep_their_corners_uvs_and_normals_and_fan_triangulate() {
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 2\n\
                    f 1 2 3\nusemtl red\nf -4/1/1 -3/2/1 -2/3/1 -1/4/1\nf 1/1 2 3\nusemtl blue\nf 1 1 2\nbevel on\n";
        let (mesh, counts) = read_str(text).unwrap();
        // A triangle with neither, a quad in two triangles with both, one with partial uvs.
        assert_eq!(mesh.triangles, [[0, 1, 2], [0, 1, 2], [0, 2, 3], [0, 1, 2]]);
        assert_eq!(mesh.material_of, [0, 7, 7, 7]);
        assert_eq!(mesh.triangle_uvs(0), None);
        assert_eq!(
            mesh.triangle_uvs(2),
            Some([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
        );
        assert_eq!(mesh.triangle_uvs(3), None);
        assert_eq!(
            mesh.triangle_normals(1),
            Some([Vec3A::Z; 3]),
            "normals are unit"
        );
        assert_eq!(
            (
                counts.degenerate,
                counts.partial_uvs,
                counts.without_material
            ),
            (1, 1, 1)
        );
        assert_eq!(counts.unknown_materials, [("blue".to_string(), 14)]);
        assert_eq!(counts.unsupported, [("bevel".to_string(), 1, 16)]);
    }
}
