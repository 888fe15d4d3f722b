//! Clean shutdown on SIGINT (Ctrl-C), SIGTERM and SIGHUP.
//!
//! The first signal sets a process-wide flag and wakes every node blocked in a wait, so the
//! node's loop sees [`requested`] and returns normally (exit code 0). A second signal while the
//! node is still shutting down ends the process at once with exit code 130.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock, Weak};

use ros2_client::dds::rustdds::mio1::Waker;

static REQUESTED: AtomicBool = AtomicBool::new(false);
static SIGNALS: AtomicUsize = AtomicUsize::new(0);
static WAKERS: Mutex<Vec<Weak<Waker>>> = Mutex::new(Vec::new());
static INSTALLED: OnceLock<Result<(), String>> = OnceLock::new();

/// Exit code when a second signal forces the process down.
pub const FORCED_EXIT_CODE: i32 = 130;

/// True once a shutdown signal arrived or [`request`] was called.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// Requests shutdown of every node in the process, as a signal would.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
    wake_all();
}

fn wake_all() {
    let Ok(mut wakers) = WAKERS.lock() else {
        return;
    };
    wakers.retain(|w| match w.upgrade() {
        Some(waker) => {
            let _ = waker.wake();
            true
        }
        None => false,
    });
}

/// Registers a waker to be woken on shutdown.
pub(crate) fn register_waker(waker: &Arc<Waker>) {
    if let Ok(mut wakers) = WAKERS.lock() {
        wakers.push(Arc::downgrade(waker));
    }
    if requested() {
        let _ = waker.wake();
    }
}

/// Installs the signal handlers (once per process; later calls return the first result).
pub fn install_signal_handlers() -> Result<(), String> {
    INSTALLED
        .get_or_init(|| {
            ctrlc::set_handler(|| {
                if SIGNALS.fetch_add(1, Ordering::SeqCst) == 0 {
                    log::info!("shutdown requested by signal; stopping");
                    request();
                } else {
                    log::warn!("second signal; exiting now");
                    std::process::exit(FORCED_EXIT_CODE);
                }
            })
            .map_err(|e| format!("cannot install the SIGINT/SIGTERM handler: {e}"))
        })
        .clone()
}
