//! How the process runs candle's CPU backend, set once at start-up (docs/benchmarks.md has
//! the measurements behind each choice; every setting yields to the environment variable of
//! the same name, so a user can still choose):
//!
//! - `RAYON_NUM_THREADS` is set to the number of threads candle would choose itself (the
//!   physical cores the process may use). Without it, candle works the number out again for
//!   every matrix multiply, reading `/proc/cpuinfo` each time (about a tenth of a decoding
//!   step).
//! - `CANDLE_NUM_THREADS` is set to 1: candle's element-wise operations then run on the
//!   calling thread, instead of a second pool whose spinning workers compete with rayon's
//!   matrix-multiply threads for the same cores.
//! - For batch work (training, evaluation, the benchmarks; not the studio), mimalloc keeps
//!   freed memory instead of giving it back to the kernel: a tensor's buffer that went back
//!   was faulted in and zeroed again, page by page, by the next tensor of its size.

use std::ffi::c_long;

/// mimalloc's `mi_option_purge_delay` (its place in `mi_option_e`, mimalloc.h, v2 and v3):
/// how long freed memory waits before it goes back to the kernel, in ms; -1 never.
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Sets the thread counts (see the module). Call it first thing in `main`, before any thread
/// exists: it changes the process's environment.
pub fn configure_threads() {
    // candle's own choice (physical cores, within the process's CPU mask), worked out once.
    let cores = candle_core::utils::get_num_threads();
    for (name, value) in [
        ("RAYON_NUM_THREADS", cores.to_string()),
        ("CANDLE_NUM_THREADS", "1".to_string()),
    ] {
        if std::env::var_os(name).is_none() {
            // SAFETY: the caller runs this before the process starts any thread.
            unsafe { std::env::set_var(name, value) };
        }
    }
}

/// Keeps freed memory in the process (batch work; see the module), unless the environment
/// sets `MIMALLOC_PURGE_DELAY`. The process's resident memory then stays at its peak.
pub fn keep_freed_memory() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: mi_option_set only stores the value; it is read when memory is freed.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1 as c_long) };
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_purge_delay_option_is_the_one_meant() {
        // mimalloc v3's default purge delay is 1000 ms (its options.c); the options beside it
        // (a deprecated one and the NUMA node count) do not start at 1000.
        if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
            // SAFETY: reads an option.
            let delay = unsafe { libmimalloc_sys::mi_option_get(super::MI_OPTION_PURGE_DELAY) };
            assert_eq!(delay, 1000);
        }
    }
}
