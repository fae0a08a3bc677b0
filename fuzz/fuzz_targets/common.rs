//! Shared by the fuzz targets: a private scratch directory per process (in RAM where /dev/shm exists)
//! and "read the whole capture" so every decode path runs.

use std::path::PathBuf;

/// A per-process scratch directory.
pub fn scratch() -> PathBuf {
    let base = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let d = base.join(format!("cellnav-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&d);
    d
}

/// Opens `path` and reads every chunk; errors are fine (they are the expected outcome for most
/// inputs), panics and hangs are what the fuzzer hunts.
pub fn read_through(path: &std::path::Path, raw: Option<&receiver::iq::RawOptions>) {
    if let Ok(mut r) = receiver::iq::open(path, raw) {
        let _ = r.info().to_json();
        // Bounded: the inputs are small, but a reader that never reaches its end must not spin forever.
        for _ in 0..10_000 {
            match r.next_chunk(4096) {
                Ok(Some(_)) => {}
                _ => break,
            }
        }
    }
}
