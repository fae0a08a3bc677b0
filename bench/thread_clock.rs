//! The calling thread's CPU time for the speed benches: `clock_gettime(CLOCK_THREAD_CPUTIME_ID)`,
//! the kernel's per-thread account at ns resolution. Included by the benches with `#[path]`.

/// CPU time of the calling thread, ns. /proc/thread-self/schedstat, used before, is tick-quantised on
/// this VM (4 ms steps) and reported 4.00 ms for a 5.3 ms wall-time case.
#[cfg(unix)]
#[allow(unsafe_code)]
pub fn thread_cpu_ns() -> Option<u64> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec for the call's duration; the clock id is a constant
    // the C library defines.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return None;
    }
    let s = u64::try_from(ts.tv_sec).ok()?;
    let ns = u64::try_from(ts.tv_nsec).ok()?;
    Some(s * 1_000_000_000 + ns)
}

/// No per-thread CPU clock elsewhere: the benches report the wall time instead.
#[cfg(not(unix))]
pub fn thread_cpu_ns() -> Option<u64> {
    None
}
