//! The worker's disk cache of bundle chunks, by hash: a worker (or every worker process of a
//! host sharing the folder) fetches a chunk once, across jobs and restarts. Each chunk is one
//! file `<dir>/<first two hex digits>/<hash in hex>`, written to a temporary name, fsynced and
//! renamed, so a concurrent reader sees a whole chunk or none; a chunk read back is checked
//! against its hash (a damaged file is dropped and fetched again). The folder is kept under a
//! size cap by removing the chunks used longest ago (a read refreshes a chunk's time), never
//! those of the bundle being assembled.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use tessera_job::bundle::{ChunkHash, chunk_hash};

/// Why the cache could not be opened or could not store a chunk: the folder concerned and
/// the OS's error (in the message, which is the whole sentence an operator reads).
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("cache folder {}: {error}", dir.display())]
    Open { dir: PathBuf, error: std::io::Error },
    /// Storing chunk `chunk`: the message names the cache's folder, where the fix is.
    #[error("cache folder {}: {error}", dir.display())]
    Store {
        dir: PathBuf,
        chunk: ChunkHash,
        error: std::io::Error,
    },
}

pub struct ChunkCache {
    dir: PathBuf,
    max_bytes: u64,
}

fn hex(h: &ChunkHash) -> String {
    h.iter().map(|b| format!("{b:02x}")).collect()
}

impl ChunkCache {
    /// A cache in `dir` (created if missing) holding at most `max_bytes` of chunks.
    pub fn open(dir: &Path, max_bytes: u64) -> Result<ChunkCache, CacheError> {
        std::fs::create_dir_all(dir).map_err(|error| CacheError::Open {
            dir: dir.to_path_buf(),
            error,
        })?;
        Ok(ChunkCache {
            dir: dir.to_path_buf(),
            max_bytes,
        })
    }

    fn path(&self, h: &ChunkHash) -> PathBuf {
        let name = hex(h);
        self.dir.join(&name[..2]).join(name)
    }

    /// Whether the cache holds chunk `h` (not read: [`ChunkCache::get`] checks the bytes).
    pub fn contains(&self, h: &ChunkHash) -> bool {
        self.path(h).is_file()
    }

    /// Chunk `h`'s bytes, if the cache holds them intact.
    pub fn get(&self, h: &ChunkHash) -> Option<Vec<u8>> {
        let path = self.path(h);
        let bytes = std::fs::read(&path).ok()?;
        if chunk_hash(&bytes) != *h {
            let _ = std::fs::remove_file(&path);
            return None;
        }
        // Used now: the last to be evicted.
        if let Ok(f) = std::fs::File::options().write(true).open(&path) {
            let _ = f.set_modified(SystemTime::now());
        }
        Some(bytes)
    }

    /// Store chunk `h` (its bytes already checked against it), atomically.
    pub fn put(&self, h: &ChunkHash, bytes: &[u8]) -> Result<(), CacheError> {
        let path = self.path(h);
        let dir = path.parent().expect("a chunk's folder");
        let fail = |error| CacheError::Store {
            dir: self.dir.clone(),
            chunk: *h,
            error,
        };
        std::fs::create_dir_all(dir).map_err(fail)?;
        tessera_job::exr::write_atomically(&path, |w| std::io::Write::write_all(w, bytes))
            .map_err(fail)
    }

    /// Remove the chunks used longest ago, other than `keep`, until the cache holds at most its
    /// cap. Returns the bytes removed.
    pub fn evict(&self, keep: &HashSet<ChunkHash>) -> u64 {
        let mut chunks: Vec<(SystemTime, u64, PathBuf)> = Vec::new();
        let mut total = 0u64;
        let keep: HashSet<String> = keep.iter().map(hex).collect();
        for sub in std::fs::read_dir(&self.dir).into_iter().flatten().flatten() {
            for entry in std::fs::read_dir(sub.path())
                .into_iter()
                .flatten()
                .flatten()
            {
                let Ok(meta) = entry.metadata() else { continue };
                let name = entry.file_name().to_string_lossy().to_string();
                if !meta.is_file() || name.starts_with('.') {
                    continue;
                }
                total += meta.len();
                if !keep.contains(&name) {
                    let used = meta.modified().unwrap_or(SystemTime::UNIX_EPOCH);
                    chunks.push((used, meta.len(), entry.path()));
                }
            }
        }
        chunks.sort();
        let mut removed = 0;
        for (_, len, path) in chunks {
            if total <= self.max_bytes {
                break;
            }
            if std::fs::remove_file(&path).is_ok() {
                total -= len;
                removed += len;
            }
        }
        removed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_that_cannot_be_made_is_named() {
        let file = std::env::temp_dir().join(format!("tessera-cache-file-{}", std::process::id()));
        std::fs::write(&file, b"not a folder").unwrap();
        let dir = file.join("cache");
        let e = ChunkCache::open(&dir, 1)
            .err()
            .expect("no folder under a file");
        assert!(
            matches!(&e, CacheError::Open { dir: d, .. } if d == &dir),
            "{e:?}"
        );
        let says = format!("cache folder {}: ", dir.display());
        assert!(e.to_string().starts_with(&says), "{e}");
        std::fs::remove_file(&file).unwrap();
    }

    #[test]
    fn chunks_round_trip_damage_is_dropped_and_the_cap_evicts_the_oldest() {
        let dir = std::env::temp_dir().join(format!("tessera-cache-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cache = ChunkCache::open(&dir, u64::MAX).unwrap();
        let chunks: Vec<Vec<u8>> = (0..4u8).map(|i| vec![i; 100]).collect();
        let hashes: Vec<ChunkHash> = chunks.iter().map(|c| chunk_hash(c)).collect();
        for (h, c) in hashes.iter().zip(&chunks) {
            assert!(!cache.contains(h));
            cache.put(h, c).unwrap();
            // Distinct times even on a coarse clock.
            let f = std::fs::File::options()
                .write(true)
                .open(cache.path(h))
                .unwrap();
            f.set_modified(
                SystemTime::UNIX_EPOCH
                    + std::time::Duration::from_secs(h[0] as u64 + 1_000 * c[0] as u64),
            )
            .unwrap();
        }
        assert_eq!(cache.get(&hashes[2]).as_ref(), Some(&chunks[2]));
        // A damaged chunk reads as missing and is removed.
        std::fs::write(cache.path(&hashes[1]), b"junk").unwrap();
        assert_eq!(cache.get(&hashes[1]), None);
        assert!(!cache.contains(&hashes[1]));
        // Left: 0 (oldest), 3, and 2 (the newest: just read). Over a cap of 150, the two used
        // longest ago go.
        let cache = ChunkCache::open(&dir, 150).unwrap();
        assert_eq!(cache.evict(&HashSet::new()), 200);
        assert!(!cache.contains(&hashes[0]) && !cache.contains(&hashes[3]));
        assert!(cache.contains(&hashes[2]));
        // A chunk of the bundle being assembled stays, however old, even over the cap.
        cache.put(&hashes[0], &chunks[0]).unwrap();
        let f = std::fs::File::options()
            .write(true)
            .open(cache.path(&hashes[0]))
            .unwrap();
        f.set_modified(SystemTime::UNIX_EPOCH).unwrap();
        let cache = ChunkCache::open(&dir, 0).unwrap();
        assert_eq!(cache.evict(&[hashes[0]].into()), 100);
        assert!(cache.contains(&hashes[0]) && !cache.contains(&hashes[2]));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
