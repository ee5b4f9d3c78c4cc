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
}
