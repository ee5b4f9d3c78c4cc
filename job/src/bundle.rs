//! A scene bundle: the scene file and exactly the files it references, by path relative to the
//! scene file's folder, addressed by the hash of their content. A job renders a bundle, so a
//! worker can render a scene it received as bytes with no shared file system. (Which files a
//! scene references is the scene format's business: `tessera-scene` collects them.)

use std::collections::BTreeMap;

/// The most bytes a bundle may hold (the scene file and every file it references).
pub const MAX_BUNDLE_BYTES: usize = 1 << 30;

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Bundle {
    /// The scene's name: the scene file's stem (the default output is `<name>.exr`).
    pub name: String,
    /// Path of the scene file inside the bundle.
    pub scene_file: String,
    /// Relative path (with `/` separators) → contents.
    pub files: BTreeMap<String, Vec<u8>>,
}

impl Bundle {
    pub fn file(&self, path: &str) -> Option<&[u8]> {
        self.files.get(path).map(Vec::as_slice)
    }

    /// SHA-256 of the bundle's canonical encoding (the scene file's path, then every file by
    /// path order, each length-prefixed): the content address the farm fetches it by.
    pub fn content_hash(&self) -> [u8; 32] {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        let mut put = |bytes: &[u8]| {
            h.update((bytes.len() as u64).to_le_bytes());
            h.update(bytes);
        };
        put(b"tessera-bundle-v1");
        put(self.scene_file.as_bytes());
        for (path, contents) in &self.files {
            put(path.as_bytes());
            put(contents);
        }
        h.finalize().into()
    }

    /// Total size of the files, in bytes.
    pub fn size(&self) -> usize {
        self.files.values().map(Vec::len).sum()
    }
}

/// Default size of the chunks a bundle travels in.
pub const DEFAULT_CHUNK_BYTES: usize = 4 << 20;

/// SHA-256 of one chunk: its content address.
pub type ChunkHash = [u8; 32];

/// The hash of a chunk's bytes.
pub fn chunk_hash(bytes: &[u8]) -> ChunkHash {
    use sha2::{Digest, Sha256};
    Sha256::digest(bytes).into()
}

/// One file of a [`Manifest`]: its path, size and the hashes of its chunks in order (every
/// chunk `chunk_bytes` long but the last).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ManifestFile {
    pub path: String,
    pub size: u64,
    pub chunks: Vec<ChunkHash>,
}

/// What a bundle is made of, chunk by chunk: a worker compares it with the chunks it already
/// has (its cache) and fetches only the others.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Manifest {
    pub name: String,
    pub scene_file: String,
    pub chunk_bytes: u32,
    pub files: Vec<ManifestFile>,
}

/// Why a manifest or its chunks do not make a bundle.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ManifestError {
    #[error("the manifest is malformed: {0}")]
    Malformed(String),
    #[error("chunk {index} of {path}: {reason}")]
    Chunk {
        path: String,
        index: usize,
        reason: String,
    },
}

impl Bundle {
    /// The bundle cut into chunks of `chunk_bytes` (at least 1), each file on its own.
    pub fn manifest(&self, chunk_bytes: usize) -> Manifest {
        let chunk_bytes = chunk_bytes.clamp(1, u32::MAX as usize);
        Manifest {
            name: self.name.clone(),
            scene_file: self.scene_file.clone(),
            chunk_bytes: chunk_bytes as u32,
            files: self
                .files
                .iter()
                .map(|(path, contents)| ManifestFile {
                    path: path.clone(),
                    size: contents.len() as u64,
                    chunks: contents.chunks(chunk_bytes).map(chunk_hash).collect(),
                })
                .collect(),
        }
    }
}

impl Manifest {
    /// Every distinct chunk, with where it is: (file index, chunk index) of its first place.
    pub fn distinct_chunks(&self) -> Vec<(ChunkHash, usize, usize)> {
        let mut seen = std::collections::HashSet::new();
        let mut out = Vec::new();
        for (f, file) in self.files.iter().enumerate() {
            for (c, h) in file.chunks.iter().enumerate() {
                if seen.insert(*h) {
                    out.push((*h, f, c));
                }
            }
        }
        out
    }

    /// The byte range of chunk `c` of file `f`.
    pub fn chunk_range(&self, f: usize, c: usize) -> std::ops::Range<usize> {
        let begin = c * self.chunk_bytes as usize;
        begin..(begin + self.chunk_bytes as usize).min(self.files[f].size as usize)
    }

    /// Total bytes of the files.
    pub fn size(&self) -> u64 {
        self.files.iter().map(|f| f.size).sum()
    }

    /// Check the manifest's shape: sizes within [`MAX_BUNDLE_BYTES`], every file with exactly
    /// the chunks its size needs, distinct paths, the scene file among them.
    pub fn check(&self) -> Result<(), ManifestError> {
        let bad = |m: String| Err(ManifestError::Malformed(m));
        if self.chunk_bytes == 0 {
            return bad("chunk size 0".into());
        }
        if self.size() > MAX_BUNDLE_BYTES as u64 {
            return bad(format!(
                "{} bytes, more than {MAX_BUNDLE_BYTES}",
                self.size()
            ));
        }
        let mut paths = std::collections::HashSet::new();
        for f in &self.files {
            if !paths.insert(f.path.as_str()) {
                return bad(format!("{} is listed twice", f.path));
            }
            if f.chunks.len() as u64 != f.size.div_ceil(self.chunk_bytes as u64) {
                return bad(format!(
                    "{}: {} chunks for {} bytes",
                    f.path,
                    f.chunks.len(),
                    f.size
                ));
            }
        }
        if !paths.contains(self.scene_file.as_str()) {
            return bad(format!("the scene file {} is not in it", self.scene_file));
        }
        Ok(())
    }

    /// Build the bundle from its chunks: `chunk(hash)` gives each distinct chunk's bytes.
    pub fn assemble(
        &self,
        mut chunk: impl FnMut(&ChunkHash) -> Result<Vec<u8>, String>,
    ) -> Result<Bundle, ManifestError> {
        let mut assembly = Assembly::new(self)?;
        for (hash, f, c) in self.distinct_chunks() {
            let bytes = chunk(&hash).map_err(|reason| ManifestError::Chunk {
                path: self.files[f].path.clone(),
                index: c,
                reason,
            })?;
            assembly.place(&hash, &bytes)?;
        }
        assembly.finish()
    }
}

/// A bundle being built from its chunks in any order: each file is allocated once at its
/// final size and every chunk copied into its places as it arrives, so memory is the bundle
/// plus the chunk in hand.
pub struct Assembly<'a> {
    manifest: &'a Manifest,
    files: Vec<Vec<u8>>,
    /// Chunk hash → its places (file, chunk index); removed once placed.
    places: std::collections::HashMap<ChunkHash, Vec<(usize, usize)>>,
}

impl<'a> Assembly<'a> {
    pub fn new(manifest: &'a Manifest) -> Result<Assembly<'a>, ManifestError> {
        manifest.check()?;
        let mut places: std::collections::HashMap<ChunkHash, Vec<(usize, usize)>> =
            std::collections::HashMap::new();
        for (f, file) in manifest.files.iter().enumerate() {
            for (c, h) in file.chunks.iter().enumerate() {
                places.entry(*h).or_default().push((f, c));
            }
        }
        Ok(Assembly {
            manifest,
            files: manifest
                .files
                .iter()
                .map(|f| vec![0u8; f.size as usize])
                .collect(),
            places,
        })
    }

    /// Whether chunk `hash` is still to be placed.
    pub fn needs(&self, hash: &ChunkHash) -> bool {
        self.places.contains_key(hash)
    }

    /// Copy chunk `hash` into its places, after checking its bytes against the hash and the
    /// length its places need.
    pub fn place(&mut self, hash: &ChunkHash, bytes: &[u8]) -> Result<(), ManifestError> {
        let Some(places) = self.places.get(hash) else {
            return Err(ManifestError::Malformed(
                "a chunk that is not in the bundle, or came twice".into(),
            ));
        };
        let (f, c) = places[0];
        let fail = |reason: String| ManifestError::Chunk {
            path: self.manifest.files[f].path.clone(),
            index: c,
            reason,
        };
        if chunk_hash(bytes) != *hash {
            return Err(fail("its bytes do not match its hash".into()));
        }
        for &(pf, pc) in places {
            let range = self.manifest.chunk_range(pf, pc);
            if range.len() != bytes.len() {
                return Err(fail(format!(
                    "{} bytes where {} belong",
                    bytes.len(),
                    range.len()
                )));
            }
            self.files[pf][range].copy_from_slice(bytes);
        }
        self.places.remove(hash);
        Ok(())
    }

    /// The bundle, once every chunk is placed.
    pub fn finish(self) -> Result<Bundle, ManifestError> {
        if !self.places.is_empty() {
            return Err(ManifestError::Malformed(format!(
                "{} chunks never arrived",
                self.places.len()
            )));
        }
        Ok(Bundle {
            name: self.manifest.name.clone(),
            scene_file: self.manifest.scene_file.clone(),
            files: self
                .manifest
                .files
                .iter()
                .map(|f| f.path.clone())
                .zip(self.files)
                .collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn content_hash_changes_with_any_byte_or_name() {
        let mut files = BTreeMap::new();
        files.insert("scene.toml".to_string(), b"[film]".to_vec());
        files.insert("m.obj".to_string(), b"v 0 0 0".to_vec());
        let a = Bundle {
            name: "a".into(),
            scene_file: "scene.toml".into(),
            files,
        };
        let mut b = a.clone();
        assert_eq!(a.content_hash(), b.content_hash());
        b.files.get_mut("m.obj").unwrap().push(b' ');
        assert_ne!(a.content_hash(), b.content_hash());
        let mut c = a.clone();
        let moved = c.files.remove("m.obj").unwrap();
        c.files.insert("n.obj".into(), moved);
        assert_ne!(a.content_hash(), c.content_hash());
        assert_eq!(a.size(), 13);
    }

    fn sample() -> Bundle {
        let mut files = BTreeMap::new();
        files.insert("scene.toml".to_string(), b"[film]\nwidth = 4".to_vec());
        // Repeated content: the same chunk in two places, fetched once.
        let obj: Vec<u8> = (0..10_000u32).map(|i| (i % 7) as u8).collect();
        files.insert("m.obj".to_string(), obj.clone());
        files.insert("copy.obj".to_string(), obj);
        files.insert("empty.mtl".to_string(), Vec::new());
        Bundle {
            name: "s".into(),
            scene_file: "scene.toml".into(),
            files,
        }
    }

    #[test]
    fn chunks_rebuild_the_same_bytes_at_any_chunk_size() {
        let b = sample();
        for size in [1, 7, 4096, 10_000, 10_001, DEFAULT_CHUNK_BYTES] {
            let m = b.manifest(size);
            m.check().unwrap();
            let mut asked = Vec::new();
            let back = m
                .assemble(|h| {
                    asked.push(*h);
                    let (_, f, c) = *m.distinct_chunks().iter().find(|d| d.0 == *h).unwrap();
                    Ok(b.files[&m.files[f].path][m.chunk_range(f, c)].to_vec())
                })
                .unwrap();
            assert_eq!(back, b, "chunk size {size}");
            assert_eq!(back.content_hash(), b.content_hash());
            let distinct: std::collections::HashSet<_> = asked.iter().collect();
            assert_eq!(distinct.len(), asked.len(), "each chunk asked for once");
        }
    }

    #[test]
    fn a_wrong_chunk_or_manifest_is_refused_with_its_place() {
        let b = sample();
        let m = b.manifest(4096);
        let e = m.assemble(|_| Ok(vec![1, 2, 3])).unwrap_err();
        assert!(e.to_string().contains("do not match its hash"), "{e}");
        let mut short = m.clone();
        short.files[0].chunks.pop(); // copy.obj: 10,000 bytes in 3 chunks
        assert!(matches!(short.check(), Err(ManifestError::Malformed(_))));
        let mut huge = m.clone();
        huge.files[0].size = MAX_BUNDLE_BYTES as u64 + 1;
        assert!(huge.check().is_err());
        let mut lost = m;
        lost.scene_file = "other.toml".into();
        assert!(lost.check().is_err());
    }
}
