//! The `sous` command line.

// Training allocates a large tensor per operation; with glibc each was a fresh mmap, paged
// in and zeroed by the kernel every time. mimalloc reuses them (a paper-config training step
// went from 7.8 s to 5.9 s, docs/benchmarks.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    sous::cli::run()
}
