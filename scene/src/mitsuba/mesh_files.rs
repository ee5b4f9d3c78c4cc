//! The mesh files Mitsuba's `ply` and `serialized` shapes read, as [`Triangles`]: PLY (ASCII and
//! binary, through `ply-rs-bw`; as Mitsuba, triangles only and texture coordinates unflipped)
//! and Mitsuba's own zlib-compressed `serialized` format (`shape_index` selects a mesh of a
//! file holding several; `src/shapes/serialized.cpp`).

use std::io::Read;

use glam::DVec3;
use ply_rs_bw::ply::{DefaultElement, Property};

use super::shapes::Triangles;
use crate::error::SceneError;

fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

fn indices(p: &Property) -> Option<Vec<i64>> {
    Some(match p {
        Property::ListChar(v) => v.iter().map(|&i| i as i64).collect(),
        Property::ListUChar(v) => v.iter().map(|&i| i as i64).collect(),
        Property::ListShort(v) => v.iter().map(|&i| i as i64).collect(),
        Property::ListUShort(v) => v.iter().map(|&i| i as i64).collect(),
        Property::ListInt(v) => v.iter().map(|&i| i as i64).collect(),
        Property::ListUInt(v) => v.iter().map(|&i| i as i64).collect(),
        _ => return None,
    })
}

/// A PLY mesh: `vertex` (`x y z`, optional `nx ny nz`, and `u v`, `s t` or `texture_u
/// texture_v`) and `face` (`vertex_indices` or `vertex_index`, triangles).
pub fn ply(file: &str, bytes: &[u8]) -> Result<Triangles, SceneError> {
    let parser = ply_rs_bw::parser::Parser::<DefaultElement>::new();
    let ply = parser
        .read_ply(&mut std::io::Cursor::new(bytes))
        .map_err(|e| SceneError::new(file, format!("not a PLY file tessera can read: {e}")))?;
    let vertices = ply
        .payload
        .get("vertex")
        .ok_or_else(|| SceneError::new(file, "PLY: no `vertex` element"))?;
    let get = |v: &DefaultElement, k: &str| v.get(k).and_then(scalar);
    let mut t = Triangles::default();
    let uv_keys = [("u", "v"), ("s", "t"), ("texture_u", "texture_v")]
        .into_iter()
        .find(|(u, v)| {
            vertices
                .first()
                .is_some_and(|e| e.contains_key(*u) && e.contains_key(*v))
        });
    let has_normals = vertices
        .first()
        .is_some_and(|e| ["nx", "ny", "nz"].iter().all(|k| e.contains_key(*k)));
    for (i, v) in vertices.iter().enumerate() {
        let xyz = (get(v, "x"), get(v, "y"), get(v, "z"));
        let (Some(x), Some(y), Some(z)) = xyz else {
            return Err(SceneError::new(
                file,
                format!("PLY: vertex {i} has no numeric x, y and z"),
            ));
        };
        let p = DVec3::new(x, y, z);
        if !p.is_finite() {
            return Err(SceneError::new(
                file,
                format!("PLY: vertex {i} is not finite"),
            ));
        }
        t.positions.push(p);
        if let Some((ku, kv)) = uv_keys {
            let (u, v) = (get(v, ku).unwrap_or(0.0), get(v, kv).unwrap_or(0.0));
            t.uvs.push([u as f32, v as f32]);
        }
        if has_normals {
            let n = DVec3::new(
                get(v, "nx").unwrap_or(0.0),
                get(v, "ny").unwrap_or(0.0),
                get(v, "nz").unwrap_or(0.0),
            );
            t.normals.push(n.normalize_or_zero());
        }
    }
    let count = t.positions.len() as i64;
    for (i, f) in ply.payload.get("face").into_iter().flatten().enumerate() {
        let list = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .and_then(indices)
            .ok_or_else(|| {
                SceneError::new(file, format!("PLY: face {i} has no vertex_indices list"))
            })?;
        if list.len() < 3 {
            return Err(SceneError::new(
                file,
                format!("PLY: face {i} has {} vertices", list.len()),
            ));
        }
        if let Some(&bad) = list.iter().find(|&&k| k < 0 || k >= count) {
            return Err(SceneError::new(
                file,
                format!("PLY: face {i} names vertex {bad}; the file has {count}"),
            ));
        }
        // Mitsuba refuses polygons; a fan over them is what every other reader does.
        for k in 1..list.len() - 1 {
            t.triangles
                .push([list[0] as u32, list[k] as u32, list[k + 1] as u32]);
        }
    }
    Ok(t)
}

const SERIALIZED_MAGIC: u16 = 0x041C;
const HAS_NORMALS: u32 = 0x1;
const HAS_TEXCOORDS: u32 = 0x2;
const HAS_TANGENTS: u32 = 0x4;
const HAS_COLORS: u32 = 0x8;
const DOUBLE_PRECISION: u32 = 0x2000;

/// Mesh `index` of a Mitsuba `serialized` file (format versions 3 and 4).
pub fn serialized(file: &str, bytes: &[u8], index: u32) -> Result<Triangles, SceneError> {
    let bad = |m: String| SceneError::new(file, format!("serialized mesh: {m}"));
    let u32_at = |at: usize| -> Result<u32, SceneError> {
        bytes
            .get(at..at + 4)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
            .ok_or_else(|| bad("the file is truncated".into()))
    };
    if bytes.len() < 4 {
        return Err(bad("the file is truncated".into()));
    }
    let version = u16::from_le_bytes([bytes[2], bytes[3]]);
    if u16::from_le_bytes([bytes[0], bytes[1]]) != SERIALIZED_MAGIC || !(3..=4).contains(&version) {
        return Err(bad(
            "not a Mitsuba serialized mesh of format version 3 or 4".into(),
        ));
    }
    let start = if index == 0 {
        0
    } else {
        let count = u32_at(bytes.len() - 4)?;
        if index >= count {
            return Err(bad(format!(
                "shape_index {index}: the file holds {count} mesh(es)"
            )));
        }
        let from_end = (count - index) as usize;
        if version == 4 {
            let at = bytes
                .len()
                .checked_sub(8 * from_end + 4)
                .ok_or_else(|| bad("its table of meshes is truncated".into()))?;
            let b = bytes
                .get(at..at + 8)
                .ok_or_else(|| bad("its table of meshes is truncated".into()))?;
            u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize
        } else {
            let at = bytes
                .len()
                .checked_sub(4 * (from_end + 1))
                .ok_or_else(|| bad("its table of meshes is truncated".into()))?;
            u32_at(at)? as usize
        }
    };
    let header = bytes
        .get(start..start + 4)
        .ok_or_else(|| bad(format!("mesh {index} starts past the end of the file")))?;
    if u16::from_le_bytes([header[0], header[1]]) != SERIALIZED_MAGIC {
        return Err(bad(format!(
            "mesh {index} does not start with the format's mark"
        )));
    }
    let version = u16::from_le_bytes([header[2], header[3]]);
    let mut z = flate2::read::ZlibDecoder::new(&bytes[start + 4..]);
    let mut r = Stream { z: &mut z, file };
    let flags = r.u32()?;
    if version == 4 {
        // The mesh's name, NUL-terminated.
        while r.bytes::<1>()?[0] != 0 {}
    }
    let vertices = r.u64()?;
    let faces = r.u64()?;
    const LIMIT: u64 = 1 << 28;
    if vertices > LIMIT || faces > LIMIT {
        return Err(bad(format!(
            "{vertices} vertices and {faces} faces: more than tessera reads"
        )));
    }
    let double = flags & DOUBLE_PRECISION != 0;
    let mut t = Triangles::default();
    let real = |r: &mut Stream| -> Result<f64, SceneError> {
        if double {
            Ok(f64::from_le_bytes(r.bytes::<8>()?))
        } else {
            Ok(f32::from_le_bytes(r.bytes::<4>()?) as f64)
        }
    };
    for _ in 0..vertices {
        let p = DVec3::new(real(&mut r)?, real(&mut r)?, real(&mut r)?);
        if !p.is_finite() {
            return Err(bad("a vertex is not finite".into()));
        }
        t.positions.push(p);
    }
    if flags & HAS_NORMALS != 0 {
        for _ in 0..vertices {
            let n = DVec3::new(real(&mut r)?, real(&mut r)?, real(&mut r)?);
            t.normals.push(n.normalize_or_zero());
        }
    }
    if flags & HAS_TEXCOORDS != 0 {
        for _ in 0..vertices {
            let (u, v) = (real(&mut r)?, real(&mut r)?);
            t.uvs.push([u as f32, v as f32]);
        }
    }
    if flags & HAS_TANGENTS != 0 {
        for _ in 0..vertices * 3 {
            real(&mut r)?;
        }
    }
    if flags & HAS_COLORS != 0 {
        for _ in 0..vertices * 3 {
            real(&mut r)?;
        }
    }
    for f in 0..faces {
        let tri = [r.u32()?, r.u32()?, r.u32()?];
        if tri.iter().any(|&i| i as u64 >= vertices) {
            return Err(bad(format!("face {f} names a vertex past the {vertices}")));
        }
        t.triangles.push(tri);
    }
    Ok(t)
}

struct Stream<'a, 'b> {
    z: &'a mut flate2::read::ZlibDecoder<&'b [u8]>,
    file: &'a str,
}

impl Stream<'_, '_> {
    fn bytes<const N: usize>(&mut self) -> Result<[u8; N], SceneError> {
        let mut b = [0u8; N];
        self.z.read_exact(&mut b).map_err(|e| {
            SceneError::new(
                self.file,
                format!("serialized mesh: its compressed data ends early or is corrupt ({e})"),
            )
        })?;
        Ok(b)
    }

    fn u32(&mut self) -> Result<u32, SceneError> {
        Ok(u32::from_le_bytes(self.bytes::<4>()?))
    }

    fn u64(&mut self) -> Result<u64, SceneError> {
        Ok(u64::from_le_bytes(self.bytes::<8>()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// A mesh to write: positions, faces.
    type TestMesh = (Vec<[f32; 3]>, Vec<[u32; 3]>);

    /// A format-4 file of `meshes`, with its table of offsets.
    fn write_serialized(meshes: &[TestMesh]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut offsets = Vec::new();
        for (p, f) in meshes {
            offsets.push(out.len() as u64);
            out.extend_from_slice(&SERIALIZED_MAGIC.to_le_bytes());
            out.extend_from_slice(&4u16.to_le_bytes());
            let mut raw = Vec::new();
            raw.extend_from_slice(&0x1000u32.to_le_bytes());
            raw.extend_from_slice(b"mesh\0");
            raw.extend_from_slice(&(p.len() as u64).to_le_bytes());
            raw.extend_from_slice(&(f.len() as u64).to_le_bytes());
            for v in p.iter().flatten() {
                raw.extend_from_slice(&v.to_le_bytes());
            }
            for i in f.iter().flatten() {
                raw.extend_from_slice(&i.to_le_bytes());
            }
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
            z.write_all(&raw).unwrap();
            out.extend(z.finish().unwrap());
        }
        for o in &offsets {
            out.extend_from_slice(&o.to_le_bytes());
        }
        out.extend_from_slice(&(meshes.len() as u32).to_le_bytes());
        out
    }

    #[test]
    fn serialized_meshes_are_read_by_index() {
        let tri = (
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        );
        let quad = (
            vec![
                [0.0, 0.0, 1.0],
                [1.0, 0.0, 1.0],
                [1.0, 1.0, 1.0],
                [0.0, 1.0, 1.0],
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        );
        let bytes = write_serialized(&[tri, quad]);
        let a = serialized("m.serialized", &bytes, 0).unwrap();
        assert_eq!(a.triangles, vec![[0, 1, 2]]);
        let b = serialized("m.serialized", &bytes, 1).unwrap();
        assert_eq!(b.triangles.len(), 2);
        assert_eq!(b.positions[2], DVec3::new(1.0, 1.0, 1.0));
        let e = serialized("m.serialized", &bytes, 2).err().unwrap();
        assert!(e.message.contains("holds 2"), "{e}");
        let e = serialized("m.serialized", &bytes[..12], 0).err().unwrap();
        assert!(e.message.contains("ends early"), "{e}");
    }

    #[test]
    fn ascii_ply_with_texture_coordinates_and_a_quad() {
        let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty float s\nproperty float t\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 0 0\n1 0 0 1 0\n1 1 0 1 1\n0 1 0 0 1\n4 0 1 2 3\n";
        let t = ply("q.ply", text.as_bytes()).unwrap();
        assert_eq!(t.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(t.uvs[2], [1.0, 1.0]);
        assert!(t.normals.is_empty());
        let bad = text.replace("4 0 1 2 3", "3 0 1 9");
        assert!(ply("q.ply", bad.as_bytes()).is_err());
        assert!(ply("q.ply", b"not a ply").is_err());
    }
}
