//! What a run will need in memory, what the machine has, and the refusal of
//! a case that does not fit (before the solver allocates, unless `--force`).

/// Solver memory per particle \[bytes\], from the arrays `Simulation` holds
/// (state, predicted state, rates, the step's start densities, the
/// neighbour grid), added to what building the scene took. Fitted to the
/// peak resident set of runs on the reference machine: `cases/valley.ron`
/// 51 MB (20 MB built scene, 3,532 fluid + 110,072 boundary particles;
/// estimate +12 %) and `cases/malpasset.ron` 300 MB (99 MB, 1,573 + 573,101;
/// estimate -6 %), while each step still copied the fluid (64 bytes per
/// fluid particle more than now): on the safe side for large fluids.
pub const BYTES_PER_FLUID_PARTICLE: f64 = 480.0;
pub const BYTES_PER_BOUNDARY_PARTICLE: f64 = 320.0;

/// Replaces what the machine has (bytes), for batch jobs with a memory
/// allowance and for tests.
pub const LIMIT_VARIABLE: &str = "DAMBREAK_MEMORY_LIMIT_BYTES";

/// The peak resident set a run of `fluid` and `boundary` particles will
/// reach, `in_use` bytes being held already (the built scene, the DEM).
pub fn estimate_bytes(fluid: usize, boundary: usize, in_use: u64) -> f64 {
    in_use as f64
        + fluid as f64 * BYTES_PER_FLUID_PARTICLE
        + boundary as f64 * BYTES_PER_BOUNDARY_PARTICLE
}

/// Has the C allocator give large freed blocks back to the system at once
/// (glibc; other allocators need nothing).
///
/// glibc maps blocks of 128 KiB and more on their own and unmaps them when
/// freed, but raises that threshold to the size of each such block freed,
/// up to 32 MiB. After the first step the solver's per-step temporaries
/// (the walls' undo list, the rate pass's band buffers, the grid's new cell
/// lists: a few MB each at 1M particles) then come from the heap, and the
/// heap keeps what they leave resident. A fixed threshold keeps the
/// resident set at what is live: `bench --particles 1000000` 140 -> 124
/// bytes per particle (README, Performance).
pub fn return_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: called first thing in `main`, before any other thread
    // allocates; mallopt only changes the allocator's policy.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}

/// `key:  <n> kB` from a /proc-style file.
fn kb_field(text: &str, key: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(key))?;
    Some(line.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024)
}

/// The process's resident set now \[bytes\] (Linux).
pub fn resident_bytes() -> Option<u64> {
    kb_field(
        &std::fs::read_to_string("/proc/self/status").ok()?,
        "VmRSS:",
    )
}

/// Memory this process can have \[bytes\] and where the number comes from:
/// [`LIMIT_VARIABLE`] if set, else the kernel's MemAvailable plus what the
/// process holds already, capped by its cgroup's memory.max (Linux; `None`
/// elsewhere, and then nothing is refused).
pub fn available_bytes() -> Result<Option<(u64, &'static str)>, String> {
    if let Ok(v) = std::env::var(LIMIT_VARIABLE) {
        let bytes = v
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|b| b.is_finite() && *b > 0.0)
            .ok_or_else(|| format!("{LIMIT_VARIABLE}={v}: expected a number of bytes > 0"))?;
        return Ok(Some((bytes as u64, LIMIT_VARIABLE)));
    }
    let Some(free) = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| kb_field(&m, "MemAvailable:"))
    else {
        return Ok(None);
    };
    let mut have = (free + resident_bytes().unwrap_or(0), "MemAvailable");
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok());
    if let Some(max) = cgroup.filter(|&m| m < have.0) {
        have = (max, "the cgroup's memory.max");
    }
    Ok(Some(have))
}

/// Refuses a run whose estimate exceeds what the machine has, unless `force`.
pub fn check_fits(fluid: usize, boundary: usize, force: bool) -> Result<(), String> {
    let need = estimate_bytes(fluid, boundary, resident_bytes().unwrap_or(0));
    let Some((have, source)) = available_bytes()? else {
        return Ok(());
    };
    if need <= have as f64 {
        return Ok(());
    }
    let gb = |b: f64| b / 1e9;
    let message = format!(
        "the run needs about {:.2} GB ({fluid} fluid particles x {BYTES_PER_FLUID_PARTICLE} B + {boundary} boundary x {BYTES_PER_BOUNDARY_PARTICLE} B + {:.2} GB in use), more than the {:.2} GB available ({source}); use a coarser spacing_m, or --force to run anyway",
        gb(need),
        gb(resident_bytes().unwrap_or(0) as f64),
        gb(have as f64)
    );
    if force {
        tracing::warn!("--force: {message}");
        return Ok(());
    }
    Err(message)
}
