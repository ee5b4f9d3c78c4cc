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

/// A corner's indices as written (1-based, or negative for relative), [`ABSENT`] where not
/// given. An index that does not fit is refused while reading (it could not be in range).
#[derive(Clone, Copy)]
struct RawCorner {
    v: i32,
    vt: i32,
    vn: i32,
}

const ABSENT: i32 = i32::MIN;

/// A face as read: its line in the chunk and its number of corners (they follow those of
/// the faces before it in the chunk's corner list). 8 bytes: faces are most of a big OBJ.
struct RawFace {
    line: u32,
    corners: u32,
}

/// Why reading a chunk stopped: a message of its own, or an index out of range, which names
/// how many elements the whole file had defined before it (known once earlier chunks are).
enum ChunkError {
    Message(String),
    Index {
        k: i64,
        /// Elements of that kind the chunk had defined before the line.
        defined: usize,
        kind: usize,
    },
}

/// What one run of whole lines of an OBJ says, read independently of the lines before it.
#[derive(Default)]
struct Chunk<'a> {
    lines: usize,
    positions: Vec<Vec3A>,
    uvs: Vec<[f32; 2]>,
    normals: Vec<Vec3A>,
    faces: Vec<RawFace>,
    /// The last face's statement is where reading failed: its corners read so far are only
    /// checked.
    last_face_failed: bool,
    /// How many positions, texture coordinates and normals the chunk had defined before each
    /// face, as runs: (first face of the run, the counts), a run starting wherever they change.
    defined: Vec<(u32, [u32; 3])>,
    corners: Vec<RawCorner>,
    /// `usemtl` statements: (faces read before it, name, line).
    usemtl: Vec<(usize, &'a str, usize)>,
    /// Statements not modelled, by keyword: (count, first line).
    unsupported: HashMap<&'a str, (usize, usize)>,
    /// The first error, at its line; nothing after it was read.
    error: Option<(usize, ChunkError)>,
}

/// Resolve a 1-based or negative (relative) OBJ index against `count` elements defined so far.
fn resolve(k: i64, count: usize, what: &str) -> Result<u32, String> {
    let n = count as i64;
    if k == 0 || k > n || k < -n {
        return Err(out_of_range(what, k, count));
    }
    Ok(if k > 0 { k - 1 } else { n + k } as u32)
}

/// The error of a face index `k` that none of the `count` elements defined before it has.
fn out_of_range(what: &str, k: i64, count: usize) -> String {
    format!("face refers to {what} {k}, but {count} {what}s are defined before it")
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

const WHAT: [&str; 3] = ["vertex", "texture coordinate", "normal"];

/// One index of a face corner as written (`kind`: 0 position, 1 texture coordinate, 2 normal;
/// only a position is required), `defined` the chunk's counts so far.
fn raw_index(part: Option<&str>, kind: usize, defined: &[usize; 3]) -> Result<i32, ChunkError> {
    let p = part.unwrap_or("");
    if p.is_empty() && kind != 0 {
        return Ok(ABSENT);
    }
    let what = WHAT[kind];
    let k: i64 = p
        .parse()
        .map_err(|_| ChunkError::Message(format!("face {what} {p:?} is not an index")))?;
    match i32::try_from(k) {
        Ok(k) if k != ABSENT => Ok(k),
        _ => Err(ChunkError::Index {
            k,
            defined: defined[kind],
            kind,
        }),
    }
}

impl<'a> Chunk<'a> {
    /// Read the whole lines of `text`, stopping at the first error.
    fn read(text: &'a str) -> Chunk<'a> {
        let mut c = Chunk::default();
        for (i, raw) in text.lines().enumerate() {
            c.lines = i + 1;
            if let Err(e) = c.statement(raw.trim_ascii(), i + 1) {
                c.error = Some((i + 1, e));
                break;
            }
        }
        c
    }

    fn statement(&mut self, line: &'a str, n: usize) -> Result<(), ChunkError> {
        let mut words = line.split_ascii_whitespace();
        let Some(key) = words.next() else {
            return Ok(());
        };
        let msg = ChunkError::Message;
        match key {
            "v" => {
                let x = finite(words.next(), "x", "vertex").map_err(msg)?;
                let y = finite(words.next(), "y", "vertex").map_err(msg)?;
                let z = finite(words.next(), "z", "vertex").map_err(msg)?;
                self.positions.push(Vec3A::new(x, y, z));
            }
            "vt" => {
                let u = finite(words.next(), "u", "texture coordinate").map_err(msg)?;
                let v = match words.next() {
                    Some(w) => finite(Some(w), "v", "texture coordinate").map_err(msg)?,
                    None => 0.0,
                };
                self.uvs.push([u, v]);
            }
            "vn" => {
                let x = finite(words.next(), "x", "normal").map_err(msg)?;
                let y = finite(words.next(), "y", "normal").map_err(msg)?;
                let z = finite(words.next(), "z", "normal").map_err(msg)?;
                let nrm = Vec3A::new(x, y, z);
                let len = nrm.length();
                // A zero normal is kept as zero: faces using it shade with the geometric one.
                self.normals.push(if len > 0.0 && len.is_finite() {
                    nrm / len
                } else {
                    Vec3A::ZERO
                });
            }
            "f" => {
                let defined = [self.positions.len(), self.uvs.len(), self.normals.len()];
                let first_corner = self.corners.len();
                let mut failed = None;
                for w in words {
                    let mut parts = slash_separated(w);
                    let mut c = RawCorner {
                        v: ABSENT,
                        vt: ABSENT,
                        vn: ABSENT,
                    };
                    let read = (|| {
                        c.v = raw_index(parts.next(), 0, &defined)?;
                        c.vt = raw_index(parts.next(), 1, &defined)?;
                        c.vn = raw_index(parts.next(), 2, &defined)?;
                        Ok(())
                    })();
                    // Kept even if it failed part-way: the indices before the failure are
                    // checked first, as reading in order would.
                    self.corners.push(c);
                    if let Err(e) = read {
                        failed = Some(e);
                        break;
                    }
                }
                let corners = self.corners.len() - first_corner;
                if failed.is_none() && corners < 3 {
                    failed = Some(msg(format!(
                        "a face needs at least 3 vertices, this one has {corners}"
                    )));
                }
                let defined = defined.map(|d| d as u32);
                if self.defined.last().is_none_or(|(_, d)| *d != defined) {
                    self.defined.push((self.faces.len() as u32, defined));
                }
                self.faces.push(RawFace {
                    line: n as u32,
                    corners: corners as u32,
                });
                if let Some(e) = failed {
                    self.last_face_failed = true;
                    return Err(e);
                }
            }
            "usemtl" => {
                let name = line["usemtl".len()..].trim_ascii();
                self.usemtl.push((self.faces.len(), name, n));
            }
            "mtllib" | "o" | "g" | "s" | "l" | "p" => {}
            k if k.starts_with('#') => {}
            k => {
                let e = self.unsupported.entry(k).or_insert((0, n));
                e.0 += 1;
            }
        }
        Ok(())
    }
}

/// `text` cut into at most `pieces` runs of whole lines, each but the last ending after a `\n`.
fn whole_lines(text: &str, pieces: usize) -> Vec<&str> {
    let mut out = Vec::with_capacity(pieces);
    let mut start = 0;
    for i in 1..pieces {
        let at = (text.len() * i / pieces).max(start);
        let Some(nl) = text.as_bytes()[at..].iter().position(|&b| b == b'\n') else {
            break;
        };
        let end = at + nl + 1;
        out.push(&text[start..end]);
        start = end;
    }
    out.push(&text[start..]);
    out
}

/// An OBJ under this size is read on one thread.
const PARALLEL_FROM_BYTES: usize = 4 << 20;

/// Read the OBJ text of `file` into `mesh`. `material` maps a `usemtl` name to a material
/// index; faces with no (known) material get `default_material()`. A big file is read on all
/// cores in runs of whole lines, then put together in order: the mesh, the counts and the
/// first error are those of reading it line by line.
pub(crate) fn read(
    file: &str,
    text: &str,
    material: &dyn Fn(&str) -> Option<u32>,
    default_material: &mut dyn FnMut() -> u32,
    mesh: &mut Mesh,
) -> Result<ObjCounts, SceneError> {
    let pieces = if text.len() < PARALLEL_FROM_BYTES {
        1
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get().min(16))
    };
    read_in(file, text, pieces, material, default_material, mesh)
}

/// [`read`] in `pieces` runs of whole lines, each on its own thread.
fn read_in(
    file: &str,
    text: &str,
    pieces: usize,
    material: &dyn Fn(&str) -> Option<u32>,
    default_material: &mut dyn FnMut() -> u32,
    mesh: &mut Mesh,
) -> Result<ObjCounts, SceneError> {
    let runs = whole_lines(text, pieces);
    let chunks: Vec<Chunk> = if runs.len() == 1 {
        vec![Chunk::read(runs[0])]
    } else {
        std::thread::scope(|s| {
            let handles: Vec<_> = runs[1..]
                .iter()
                .map(|run| s.spawn(move || Chunk::read(run)))
                .collect();
            let mut chunks = vec![Chunk::read(runs[0])];
            chunks.extend(
                handles
                    .into_iter()
                    .map(|h| h.join().expect("reading an OBJ run panicked")),
            );
            chunks
        })
    };

    let mut counts = ObjCounts::default();
    // This file's elements are appended after those of earlier files.
    let base = [mesh.positions.len(), mesh.uvs.len(), mesh.normals.len()];
    let mut current: Option<u32> = None;
    let mut unsupported: HashMap<&str, (usize, usize)> = HashMap::new();
    let mut corners: Vec<Corner> = Vec::new();
    let mut first_line = 0;
    for chunk in chunks {
        let at = |line: usize, m: String| SceneError::at(file, first_line + line, m);
        // Elements of this file defined before the chunk.
        let before = [
            mesh.positions.len() - base[0],
            mesh.uvs.len() - base[1],
            mesh.normals.len() - base[2],
        ];
        mesh.positions.extend_from_slice(&chunk.positions);
        mesh.uvs.extend_from_slice(&chunk.uvs);
        mesh.normals.extend_from_slice(&chunk.normals);
        // Each face after the usemtl statements before it; the chunk's last ones are for the
        // next chunk's faces.
        let mut usemtl = chunk.usemtl.iter().peekable();
        let mut defined_runs = chunk.defined.iter().peekable();
        let mut defined_here = [0u32; 3];
        let mut first = 0;
        for f in 0..=chunk.faces.len() {
            while let Some((_, name, line)) = usemtl.next_if(|u| u.0 <= f) {
                current = Some(use_material(
                    name,
                    first_line + line,
                    material,
                    default_material,
                    &mut counts,
                ));
            }
            let Some(face) = chunk.faces.get(f) else {
                break;
            };
            while let Some((_, d)) = defined_runs.next_if(|r| r.0 as usize <= f) {
                defined_here = *d;
            }
            let line = face.line as usize;
            let defined = |kind: usize| before[kind] + defined_here[kind] as usize;
            let index = |kind: usize, k: i32| -> Result<u32, SceneError> {
                if k == ABSENT {
                    return Ok(NO_INDEX);
                }
                resolve(k as i64, defined(kind), WHAT[kind])
                    .map(|i| i + base[kind] as u32)
                    .map_err(|m| at(line, m))
            };
            corners.clear();
            let corners_of_face = &chunk.corners[first..first + face.corners as usize];
            first += face.corners as usize;
            for c in corners_of_face {
                corners.push(Corner {
                    v: index(0, c.v)?,
                    vt: index(1, c.vt)?,
                    vn: index(2, c.vn)?,
                });
            }
            if chunk.last_face_failed && f + 1 == chunk.faces.len() {
                break;
            }
            let id = match current {
                Some(id) => id,
                None => {
                    counts.without_material += 1;
                    default_material()
                }
            };
            add_face(&corners, id, mesh, &mut counts);
        }
        for (key, (count, line)) in chunk.unsupported {
            let e = unsupported.entry(key).or_insert((0, first_line + line));
            e.0 += count;
        }
        if let Some((line, e)) = chunk.error {
            return Err(at(
                line,
                match e {
                    ChunkError::Message(m) => m,
                    ChunkError::Index { k, defined, kind } => {
                        out_of_range(WHAT[kind], k, before[kind] + defined)
                    }
                },
            ));
        }
        first_line += chunk.lines;
    }
    let mut unsupported: Vec<(String, usize, usize)> = unsupported
        .into_iter()
        .map(|(k, (count, line))| (k.to_string(), count, line))
        .collect();
    unsupported.sort_by_key(|u| u.2);
    counts.unsupported = unsupported;
    Ok(counts)
}

/// The material a `usemtl name` at `line` switches to: its own, or (unknown, and counted) the
/// default.
fn use_material(
    name: &str,
    line: usize,
    material: &dyn Fn(&str) -> Option<u32>,
    default_material: &mut dyn FnMut() -> u32,
    counts: &mut ObjCounts,
) -> u32 {
    match material(name) {
        Some(id) => id,
        None => {
            if !counts.unknown_materials.iter().any(|(m, _)| m == name) {
                counts.unknown_materials.push((name.to_string(), line));
            }
            default_material()
        }
    }
}

/// A face's triangles (a fan), their material and their corners' texture coordinates and
/// normals (only if all corners give them), appended to `mesh`; degenerate ones dropped.
fn add_face(corners: &[Corner], id: u32, mesh: &mut Mesh, counts: &mut ObjCounts) {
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

    /// `read_in` in `pieces` runs: the mesh, the counts (as printed) or the error.
    fn read_pieces(text: &str, pieces: usize) -> Result<(Mesh, String), SceneError> {
        // Something of an earlier file in the mesh: indices are offset past it.
        let mut mesh = Mesh {
            positions: vec![Vec3A::X; 2],
            uvs: vec![[0.5, 0.5]],
            ..Mesh::default()
        };
        let named = |n: &str| (n == "red").then_some(7).or((n == "blue").then_some(3));
        let mut defaults = 0;
        let counts = read_in(
            "a.obj",
            text,
            pieces,
            &named,
            &mut || {
                defaults += 1;
                0
            },
            &mut mesh,
        )?;
        Ok((mesh, format!("{counts:?} defaults {defaults}")))
    }

    /// Read in runs of whole lines on many threads, an OBJ gives what reading it line by line
    /// does: the same mesh and counts, or the same first error (message and line), wherever
    /// the runs are cut — including errors whose message counts what earlier runs defined.
    #[test]
    fn reading_in_runs_is_reading_line_by_line() {
        let mut good = String::from("# a test\r\nmtllib x.mtl\n");
        for i in 0..60 {
            let (x, z) = ((i % 8) as f32, (i / 8) as f32);
            good += &format!(
                "v {x} 0 {z}\nv {} 0 {z}\nv {x} 1 {}\nvt 0 {i}\nvn 0 1 0\n",
                x + 1.0,
                z + 1.0
            );
            good += match i % 6 {
                0 => "usemtl red\nf -3 -2 -1\n",
                1 => "f -3/-1 -2/-1 -1/-1\nusemtl green\n",
                2 => "f -3//-1 -2//-1 -1//-1 -3//-1\nbevel on\n",
                3 => "usemtl blue\r\nf -3/-1/-1 -2/-1/-1 -1/-1/-1\nf -3 -3 -2\n",
                4 => "f -3/1 -2 -1\ncstype bspline\n",
                _ => "g part\ns 1\nf 3 4 5 6\n",
            };
        }
        good += "f 1 2 3\n";
        let mut texts = vec![good.clone()];
        for bad in [
            "v 1 nan 0\n",
            "f 1 2 999\n",
            "f 1 x 2\n",
            "f 99999 x 2\n",
            "f 1 2\n",
            "f 1/99999999999 2 3\n",
            "f 0 1 2\n",
            "f -9999 1 2\n",
            "f 1/1/1 2/1/9999 3\n",
            "vt 0 x\n",
        ] {
            // The error near the start, in the middle and at the end.
            for at in [10, good.len() / 2, good.len()] {
                let cut = good[..at].rfind('\n').map_or(0, |i| i + 1);
                texts.push(format!("{}{bad}{}", &good[..cut], &good[cut..]));
            }
        }
        for text in &texts {
            let whole = read_pieces(text, 1);
            for pieces in [2, 3, 5, 8, 13] {
                assert_eq!(read_pieces(text, pieces), whole, "{pieces} pieces");
            }
        }
        let (mesh, _) = read_pieces(&good, 1).unwrap();
        assert!(mesh.triangles.len() > 60 && !mesh.uv_triangles.is_empty());
        assert!(texts[1..].iter().all(|t| read_pieces(t, 1).is_err()));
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
