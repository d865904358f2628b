//! The C library's heap, where software rendering keeps its per-frame buffers.
//!
//! lavapipe (Mesa's software Vulkan, which draws wherever there is no GPU: CI, servers, the
//! studio on a machine without a driver) allocates its per-frame working memory with the C
//! library's `malloc`. glibc gives the free top of its heap back to the kernel once more than
//! 128 KiB is free there (`M_TRIM_THRESHOLD`), so every frame faulted those buffers in and
//! zeroed them again: perf put a fifth of `render --video`'s main thread in page faults and
//! `madvise`. Keeping up to 256 MiB free at the top (and serving blocks of up to 32 MiB from
//! the heap rather than from fresh mappings) took the cereal record at 640x360 from
//! 10.2-11.3 to 16.5-18.8 frames/s with the same peak memory (docs/benchmarks.md). At 32 and
//! 64 MiB most of the gain was lost: a frame frees more than that at once.
//!
//! Rust's own memory is mimalloc's and is not affected.

/// Free memory glibc keeps at the top of its heap.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: libc::c_int = 256 << 20;
/// Blocks up to this size come from the heap; glibc's largest allowed value on 64-bit.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 32 << 20;

/// Sets the thresholds above (glibc on Linux; elsewhere nothing), unless the environment
/// already chooses them (`MALLOC_TRIM_THRESHOLD_`, `MALLOC_MMAP_THRESHOLD_` or a malloc
/// setting in `GLIBC_TUNABLES`). Returns whether it set them.
pub fn keep_c_heap() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        if environment_chooses() {
            return false;
        }
        // SAFETY: mallopt only stores the values (under glibc's arena lock); glibc reads
        // them when memory is freed or allocated.
        unsafe {
            libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
                && libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

/// Whether the environment sets glibc's malloc thresholds itself.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn environment_chooses() -> bool {
    ["MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_"]
        .iter()
        .any(|v| std::env::var_os(v).is_some())
        || std::env::var("GLIBC_TUNABLES").is_ok_and(|t| t.contains("glibc.malloc."))
}

#[cfg(test)]
mod tests {
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_takes_both_thresholds() {
        // scripts/test sets neither; where a user's environment does, sous leaves it.
        if !super::environment_chooses() {
            assert!(super::keep_c_heap(), "glibc refused a threshold");
        }
    }
}
