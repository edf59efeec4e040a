//! How fast this machine gives a process memory it has not touched yet: writes MIB
//! mebibytes (default 450, about what the first frames of two threads take at 1.35M
//! vertices), frees them, and does it again, after a pause of PAUSE seconds between
//! rounds (default 0), three rounds:
//!
//! ```text
//! GLIBC_TUNABLES=glibc.malloc.hugetlb=1 cargo run --release -p stf-core --example fresh_pages -- [MIB] [PAUSE]
//! ```
//!
//! (the variable puts the block on huge pages, as `stf` does, ARCHITECTURE.md D21). On a
//! physical machine every round is the kernel zeroing pages, over 10 GB/s. A VM whose
//! balloon reports free pages to its host gives them back there a few seconds after they
//! are freed, and the first write to each then waits on the host: with a pause of a few
//! seconds every round is slow, without one only the first (README, production scale).

use std::time::{Duration, Instant};

fn main() {
    let mut args = std::env::args().skip(1);
    let mib: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(450);
    let pause: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(0);
    for round in 1..=3 {
        if round > 1 {
            std::thread::sleep(Duration::from_secs(pause));
        }
        let start = Instant::now();
        // Mapped fresh (above glibc's mmap threshold) and written whole.
        let block = vec![1u8; mib << 20];
        let took = start.elapsed().as_secs_f64();
        std::hint::black_box(&block);
        drop(block);
        println!(
            "round {round}: {mib} MiB written in {:.3} s ({:.2} GB/s)",
            took,
            (mib << 20) as f64 / took / 1e9
        );
    }
}
