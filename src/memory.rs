//! How the process gives memory back.

/// Large blocks (128 KiB and up: a scene's text, its triangles' boxes, the BVH's nodes) get a
/// mapping of their own, and go back to the system when they are freed.
///
/// That is glibc's rule until a process frees such a block; glibc then raises the size that
/// gets a mapping to the freed block's (up to 32 MiB), so that later blocks of up to that size
/// come from the heap, where freed memory stays resident. Loading a big scene frees many large
/// temporaries one after the other, and with the raise a load of 10⁶ triangles ends with about
/// a quarter of its resident memory in freed blocks, which raise the peak of the steps after
/// them. Setting the size once turns the raise off.
pub fn return_large_frees_to_the_system() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets an allocator parameter; it runs before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}
