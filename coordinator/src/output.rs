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

/// Check that `output` can be written (a file, in a folder that exists and takes new files)
/// and lock it. Errors name the path and the fix.
pub fn lock(output: &Path) -> Result<OutputLock, String> {
    let shown = output.display();
    if output.is_dir() {
        return Err(format!(
            "-o {shown} is a folder: name a file in it, e.g. -o {}",
            output.join("image.exr").display()
        ));
    }
    let folder = match output.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !folder.is_dir() {
        return Err(format!(
            "cannot write {shown}: the folder {} does not exist",
            folder.display()
        ));
    }
    let path = lock_path(output);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|e| {
            format!(
                "cannot write in {} ({e}), so not {shown} either: choose another -o",
                folder.display()
            )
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
            return Err(format!(
                "{holder} is rendering {shown}: wait for it to finish, or choose another -o"
            ));
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(format!("cannot lock {} ({e})", path.display()));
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
            second.contains("is rendering") && second.contains("pid"),
            "{second}"
        );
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
        assert!(lock(&dir).unwrap_err().contains("is a folder"));
        let missing = lock(&dir.join("no/such/x.exr")).unwrap_err();
        assert!(missing.contains("does not exist"), "{missing}");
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
