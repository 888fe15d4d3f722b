//! Clean shutdown on SIGINT (Ctrl-C), SIGTERM and SIGHUP.
//!
//! The first signal sets a process-wide flag and wakes every node blocked in a wait, so the
//! node's loop sees [`requested`] and returns normally (exit code 0). A second signal while the
//! node is still shutting down ends the process at once with exit code 130.
//!
//! Supervision: a process started with [`PARENT_PIPE_VAR`]` = stdin` (as `radar launch`
//! starts its nodes, with a pipe it holds open on stdin) also shuts down when that pipe
//! closes, which the kernel does when the supervisor dies by any means, `kill -9` included: a
//! node never outlives its launcher.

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

/// Environment variable naming the pipe whose end means "the supervisor is gone"; its one
/// accepted value is `stdin`.
pub const PARENT_PIPE_VAR: &str = "RADAR_PARENT_PIPE";

static WATCHING: OnceLock<()> = OnceLock::new();

/// With [`PARENT_PIPE_VAR`]` = stdin`, starts (once per process) a thread that reads stdin
/// until end of file or an error, then requests shutdown. Without it, does nothing.
pub fn watch_parent_pipe() {
    if std::env::var(PARENT_PIPE_VAR).ok().as_deref() != Some("stdin") {
        return;
    }
    WATCHING.get_or_init(|| {
        let spawned = std::thread::Builder::new()
            .name("parent-pipe".into())
            .spawn(|| {
                use std::io::Read as _;
                let mut stdin = std::io::stdin();
                let mut buf = [0u8; 64];
                while matches!(stdin.read(&mut buf), Ok(n) if n > 0) {}
                log::warn!("the supervising process is gone (its pipe closed); stopping");
                request();
            });
        if let Err(e) = spawned {
            log::warn!("cannot watch the supervisor's pipe: {e}");
        }
    });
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
