//! How loading a scene gives memory back.
//!
//! glibc gives a block its own mapping, returned to the system when it is freed, only above a
//! size (the mmap threshold). By default that size starts at 128 KiB and rises to each large
//! block freed (up to 32 MiB), so that later blocks of up to that size come from the heap,
//! where freed memory stays resident. Loading a big scene frees many large temporaries one
//! after the other (growing vectors, the faces as read, the BVH build's records), and with the
//! rise a load of 10⁶ triangles ends with about a quarter of its resident memory in freed
//! blocks, which raise the peak of the steps after them.
//!
//! So while a scene loads, [`Loading`] holds the size at 128 KiB. Outside a load the heap is
//! the better rule: a worker fetching a bundle or a coordinator serving one allocates and frees
//! a chunk of some megabytes per message, and a fresh mapping for each costs page faults and
//! zeroing (a 1 GB bundle reached 8 workers about 25 % slower with the low size kept always).
//! When the last load ends, the size is set to 32 MiB, the top of glibc's own rise.

use std::sync::Mutex;

/// The mmap threshold while a scene loads (glibc's starting value).
const LOADING_THRESHOLD: i32 = 128 * 1024;

/// The mmap threshold between loads (the most glibc's own rise reaches on 64-bit targets).
const SERVING_THRESHOLD: i32 = 32 * 1024 * 1024;

/// How many loads are running in this process.
static LOADS: Mutex<usize> = Mutex::new(0);

/// Held while a scene loads (parsing or building): blocks of 128 KiB and more get their own
/// mapping and go back to the system when freed. Loads may overlap and nest; the last one to
/// end restores the heap for medium blocks.
#[must_use = "the threshold is held only while the guard lives"]
pub struct Loading(());

impl Loading {
    pub fn start() -> Loading {
        let mut loads = LOADS.lock().unwrap_or_else(|e| e.into_inner());
        if *loads == 0 {
            set_mmap_threshold(LOADING_THRESHOLD);
        }
        *loads += 1;
        Loading(())
    }
}

impl Drop for Loading {
    fn drop(&mut self) {
        let mut loads = LOADS.lock().unwrap_or_else(|e| e.into_inner());
        *loads -= 1;
        if *loads == 0 {
            set_mmap_threshold(SERVING_THRESHOLD);
        }
    }
}

fn set_mmap_threshold(bytes: i32) {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets an allocator parameter. It takes the main arena's lock; other
    // threads read the threshold without one, as they do when glibc's own free() raises it.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, bytes);
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    let _ = bytes;
}
