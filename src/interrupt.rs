//! Ctrl-C (SIGINT) and SIGTERM (what Slurm sends at a job's time limit) as a cancel
//! flag: the first sets it, so that a long job stops at its next check and keeps what it
//! finished (a tiled `detect` keeps its journal); a second Ctrl-C ends the process at once
//! (exit status 130). Unix only; elsewhere the flag is never set by a signal.

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// The flag the signals set.
pub fn flag() -> &'static AtomicBool {
    &INTERRUPTED
}

#[cfg(unix)]
mod os {
    use super::INTERRUPTED;
    use std::sync::atomic::Ordering;

    /// SIGINT and SIGTERM on every Unix blockscan builds for.
    const SIGINT: i32 = 2;
    const SIGTERM: i32 = 15;

    unsafe extern "C" {
        fn signal(signum: i32, handler: extern "C" fn(i32)) -> usize;
        fn _exit(status: i32) -> !;
    }

    /// Sets the flag; the second signal exits. Only async-signal-safe calls.
    extern "C" fn on_signal(_: i32) {
        if INTERRUPTED.swap(true, Ordering::SeqCst) {
            // SAFETY: `_exit` is async-signal-safe and takes any status.
            unsafe { _exit(130) }
        }
    }

    pub fn install() {
        // SAFETY: the handler only touches an atomic and calls `_exit`.
        unsafe {
            signal(SIGINT, on_signal);
            signal(SIGTERM, on_signal);
        }
    }
}

/// Installs the handlers (once is enough; again does no harm) and returns the flag.
pub fn install() -> &'static AtomicBool {
    #[cfg(unix)]
    os::install();
    &INTERRUPTED
}

/// Whether a signal has set the flag.
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::Relaxed)
}
