//! Matching: which remote readers each of our writers has matched, and the other way round.
//!
//! A thread per node drains the participant's DDS status events (the job ros2-client's
//! `Spinner` would do, which the runtime does not run) and keeps the sets up to date; it also
//! logs QoS incompatibilities with the topic's name, the usual reason two nodes do not talk.

use std::collections::{BTreeSet, HashMap};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token, Waker};
use ros2_client::dds::rustdds::{DomainParticipant, DomainParticipantStatusEvent, GUID};

const EVENTS: Token = Token(0);
const STOP: Token = Token(1);

#[derive(Debug, Default)]
pub(crate) struct State {
    /// Local writer → matched remote readers.
    writers: HashMap<GUID, BTreeSet<GUID>>,
    /// Local reader → matched remote writers.
    readers: HashMap<GUID, BTreeSet<GUID>>,
    /// Our endpoints' topic names, for messages.
    topics: HashMap<GUID, String>,
}

impl State {
    pub(crate) fn subscriptions_of(&self, writer: GUID) -> usize {
        self.writers.get(&writer).map_or(0, BTreeSet::len)
    }

    pub(crate) fn publishers_of(&self, reader: GUID) -> usize {
        self.readers.get(&reader).map_or(0, BTreeSet::len)
    }
}

#[derive(Debug, Default)]
pub(crate) struct Shared {
    state: Mutex<State>,
    changed: Condvar,
}

impl Shared {
    pub(crate) fn name(&self, guid: GUID, topic: &str) {
        if let Ok(mut s) = self.state.lock() {
            s.topics.insert(guid, topic.to_owned());
        }
    }

    pub(crate) fn subscriptions_of(&self, writer: GUID) -> usize {
        self.state
            .lock()
            .map(|s| s.subscriptions_of(writer))
            .unwrap_or(0)
    }

    pub(crate) fn publishers_of(&self, reader: GUID) -> usize {
        self.state
            .lock()
            .map(|s| s.publishers_of(reader))
            .unwrap_or(0)
    }

    /// Waits until `count(state) >= n`, `timeout` or shutdown; returns whether it got there.
    pub(crate) fn wait_until(
        &self,
        n: usize,
        timeout: Duration,
        count: impl Fn(&State) -> usize,
    ) -> bool {
        let deadline = Instant::now() + timeout;
        let Ok(mut guard) = self.state.lock() else {
            return false;
        };
        loop {
            if count(&guard) >= n {
                return true;
            }
            let now = Instant::now();
            if now >= deadline || crate::shutdown::requested() {
                return false;
            }
            // Woken on every change; the slice bounds the wait for a shutdown request.
            let slice = (deadline - now).min(Duration::from_millis(100));
            guard = match self.changed.wait_timeout(guard, slice) {
                Ok((g, _)) => g,
                Err(_) => return false,
            };
        }
    }

    fn apply(&self, event: DomainParticipantStatusEvent) {
        let Ok(mut s) = self.state.lock() else {
            return;
        };
        match event {
            DomainParticipantStatusEvent::RemoteReaderMatched {
                local_writer,
                remote_reader,
            } => {
                s.writers
                    .entry(local_writer)
                    .or_default()
                    .insert(remote_reader);
            }
            DomainParticipantStatusEvent::RemoteWriterMatched {
                local_reader,
                remote_writer,
            } => {
                s.readers
                    .entry(local_reader)
                    .or_default()
                    .insert(remote_writer);
            }
            DomainParticipantStatusEvent::ReaderLost { guid, .. } => {
                for set in s.writers.values_mut() {
                    set.remove(&guid);
                }
            }
            DomainParticipantStatusEvent::WriterLost { guid, .. } => {
                for set in s.readers.values_mut() {
                    set.remove(&guid);
                }
            }
            DomainParticipantStatusEvent::ParticipantLost { id, .. } => {
                let state = &mut *s;
                for set in state.writers.values_mut().chain(state.readers.values_mut()) {
                    set.retain(|g| g.prefix != id);
                }
            }
            DomainParticipantStatusEvent::RemoteReaderQosIncompatible {
                local_writer,
                requested_qos,
                offered_qos,
                ..
            } => {
                let topic = s.topics.get(&local_writer).cloned().unwrap_or_default();
                log::warn!(
                    "{topic}: a remote reader requests QoS our writer does not offer; they will \
                     not talk (requested {requested_qos:?}, offered {offered_qos:?})"
                );
            }
            DomainParticipantStatusEvent::RemoteWriterQosIncompatible {
                local_reader,
                requested_qos,
                offered_qos,
                ..
            } => {
                let topic = s.topics.get(&local_reader).cloned().unwrap_or_default();
                log::warn!(
                    "{topic}: a remote writer offers QoS our reader cannot accept; they will not \
                     talk (requested {requested_qos:?}, offered {offered_qos:?})"
                );
            }
            _ => return,
        }
        drop(s);
        self.changed.notify_all();
    }
}

/// The status thread of one node.
pub(crate) struct Graph {
    pub(crate) shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    waker: Arc<Waker>,
    thread: Option<JoinHandle<()>>,
}

impl Graph {
    pub(crate) fn start(participant: &DomainParticipant) -> std::io::Result<Self> {
        let mut listener = participant.status_listener();
        let mut poll = Poll::new()?;
        poll.registry()
            .register(&mut listener, EVENTS, Interest::READABLE)?;
        let waker = Arc::new(Waker::new(poll.registry(), STOP)?);
        let shared = Arc::new(Shared::default());
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let shared = Arc::clone(&shared);
            let stop = Arc::clone(&stop);
            std::thread::Builder::new()
                .name("radar-dds-status".into())
                .spawn(move || {
                    use ros2_client::dds::rustdds::StatusEvented as _;
                    let mut events = Events::with_capacity(16);
                    while !stop.load(Ordering::SeqCst) {
                        if let Err(e) = poll.poll(&mut events, Some(Duration::from_millis(200)))
                            && e.kind() != std::io::ErrorKind::Interrupted
                        {
                            log::error!("DDS status thread: {e}");
                            break;
                        }
                        while let Some(event) = listener.try_recv_status() {
                            shared.apply(event);
                        }
                    }
                })?
        };
        Ok(Self {
            shared,
            stop,
            waker,
            thread: Some(thread),
        })
    }
}

impl Drop for Graph {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = self.waker.wake();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}
