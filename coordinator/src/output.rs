//! The output image, guarded: its path is checked before anything renders, it is locked while
//! a job writes it (a second run of the same output is refused, not raced), and an existing
//! image is replaced only when it is this job's own: one its journal continues, or one the
//! user asked to render again (`--fresh`, `--overwrite`).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use tessera_job::exr;

/// A held lock on an output: the file `OUT.lock` beside it, locked (`flock`) for as long as
/// this value lives, and removed when it is dropped. A crashed holder's lock is released by
/// the kernel; its file is reused.
#[derive(Debug)]
pub struct OutputLock {
    file: File,
    path: PathBuf,
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

/// The lock file of `output`.
pub fn lock_path(output: &Path) -> PathBuf {
    beside(output, ".lock")
}

/// `OUT.exr` + `suffix`, in the output's folder (its lock, its journal's folder).
pub(crate) fn beside(output: &Path, suffix: &str) -> PathBuf {
    let mut name = output
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(suffix);
    output.with_file_name(name)
}

/// Why an output cannot be written or locked. Each names the path and the fix.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("-o {} is a folder: name a file in it, e.g. -o {}", .output.display(), .output.join("image.exr").display())]
    IsFolder { output: PathBuf },
    #[error("cannot write {}: the folder {} does not exist", .output.display(), .folder.display())]
    NoFolder { output: PathBuf, folder: PathBuf },
    #[error("cannot write in {} ({source}), so not {} either: choose another -o", .folder.display(), .output.display())]
    Unwritable {
        output: PathBuf,
        folder: PathBuf,
        source: std::io::Error,
    },
    #[error("{holder} is rendering {}: wait for it to finish, or choose another -o", .output.display())]
    Held { output: PathBuf, holder: String },
    #[error("cannot lock {} ({source})", .path.display())]
    Lock {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Check that `output` can be written (a file, in a folder that exists and takes new files)
/// and lock it.
pub fn lock(output: &Path) -> Result<OutputLock, OutputError> {
    let owned = || output.to_path_buf();
    if output.is_dir() {
        return Err(OutputError::IsFolder { output: owned() });
    }
    let folder = match output.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !folder.is_dir() {
        return Err(OutputError::NoFolder {
            output: owned(),
            folder,
        });
    }
    let path = lock_path(output);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|source| OutputError::Unwritable {
            output: owned(),
            folder: folder.clone(),
            source,
        })?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            let holder = holder.trim();
            let holder = if holder.is_empty() {
                "another tessera".to_string()
            } else {
                format!("another tessera ({holder})")
            };
            return Err(OutputError::Held {
                output: owned(),
                holder,
            });
        }
        Err(std::fs::TryLockError::Error(source)) => {
            return Err(OutputError::Lock { path, source });
        }
    }
    // Who holds it, for the message another run prints.
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let _ = file.set_len(0);
    let _ = file.rewind();
    let _ = writeln!(file, "pid {} on {}", std::process::id(), host.trim());
    let _ = file.sync_all();
    Ok(OutputLock { file, path })
}

/// What is at the output path already.
#[derive(Debug, PartialEq)]
pub enum Existing {
    Nothing,
    /// This job's image, with this many samples in it.
    Ours {
        samples: u64,
    },
    /// Another image (why it is not this job's).
    Other(String),
}

/// Look at the image at `output` (its header only) for image `image_id`.
pub fn existing(output: &Path, image_id: &str) -> Existing {
    if !output.exists() {
        return Existing::Nothing;
    }
    match exr::read_stamp(output) {
        Ok(Some(s)) if s.image_id == image_id => Existing::Ours { samples: s.samples },
        Ok(Some(s)) => Existing::Other(format!(
            "holds another image (image {}: another scene or other settings)",
            s.image_id
        )),
        Ok(None) => Existing::Other("was not written by tessera".to_string()),
        Err(_) => Existing::Other("is not an OpenEXR image".to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tessera-output-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn one_lock_per_output_released_on_drop() {
        let dir = temp("lock");
        let out = dir.join("a.exr");
        let held = lock(&out).unwrap();
        assert!(lock_path(&out).exists());
        let second = lock(&out).unwrap_err();
        assert!(
            matches!(&second, OutputError::Held { holder, .. } if holder.contains("pid")),
            "{second}"
        );
        assert!(second.to_string().contains("is rendering"), "{second}");
        // Another output in the same folder is not locked.
        drop(lock(&dir.join("b.exr")).unwrap());
        drop(held);
        assert!(!lock_path(&out).exists());
        drop(lock(&out).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unwritable_outputs_are_named_before_rendering() {
        let dir = temp("paths");
        let folder = lock(&dir).unwrap_err();
        assert!(matches!(folder, OutputError::IsFolder { .. }), "{folder}");
        assert!(folder.to_string().contains("is a folder"));
        let missing = lock(&dir.join("no/such/x.exr")).unwrap_err();
        assert!(matches!(missing, OutputError::NoFolder { .. }), "{missing}");
        assert!(missing.to_string().contains("does not exist"), "{missing}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn existing_images_are_told_apart() {
        let dir = temp("existing");
        let out = dir.join("x.exr");
        assert_eq!(existing(&out, "j"), Existing::Nothing);
        std::fs::write(&out, b"not an image").unwrap();
        assert!(matches!(existing(&out, "j"), Existing::Other(w) if w.contains("not an OpenEXR")));
        let film = tessera_job::Film::new(2, 2, 2);
        let stamp = |id: &str| exr::Stamp {
            image_id: id.into(),
            samples: 3,
        };
        exr::write_film(&out, &film, &stamp("j")).unwrap();
        assert_eq!(existing(&out, "j"), Existing::Ours { samples: 3 });
        assert!(matches!(existing(&out, "k"), Existing::Other(w) if w.contains("image j")));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
