//! Hand-over from a thread of a stage's own (a serial port reader, zenoh's
//! callbacks) to the stage loop: a bounded queue that drops when full, and a
//! socket the stage waits on, readable while something may be waiting.
//!
//! A datagram socket pair alone would do both, but holds only
//! `net.unix.max_dgram_qlen` datagrams (10 by default): a stage descheduled for a
//! tenth of a second would lose the 100 Hz messages behind them.

use std::collections::VecDeque;
use std::io;
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::net::UnixDatagram;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

struct Shared {
    queue: Mutex<VecDeque<Vec<u8>>>,
    capacity: usize,
    dropped: AtomicU64,
    /// Written to whenever the queue was empty; never waits.
    wake_tx: UnixDatagram,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, VecDeque<Vec<u8>>> {
        // A thread that panicked while holding it left the queue consistent.
        self.queue.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The producing side; clone it for each thread.
#[derive(Clone)]
pub struct HandoffSender(Arc<Shared>);

impl HandoffSender {
    /// Queues `item`; `false` (and counted) when the queue is full.
    pub fn push(&self, item: Vec<u8>) -> bool {
        let was_empty = {
            let mut q = self.0.lock();
            if q.len() >= self.0.capacity {
                self.0.dropped.fetch_add(1, Ordering::Relaxed);
                return false;
            }
            q.push_back(item);
            q.len() == 1
        };
        if was_empty {
            // A full socket already holds a wake-up; a gone stage reads nothing.
            let _ = self.0.wake_tx.send(&[1]);
        }
        true
    }
}

/// The stage's side: wait on [`Handoff::fd`], then [`Handoff::pop`] until `None`
/// (or as many as it wants: the descriptor stays readable while any remain).
pub struct Handoff {
    shared: Arc<Shared>,
    wake_rx: UnixDatagram,
    taken: VecDeque<Vec<u8>>,
}

impl Handoff {
    pub fn new(capacity: usize) -> io::Result<(Self, HandoffSender)> {
        let (wake_tx, wake_rx) = UnixDatagram::pair()?;
        wake_tx.set_nonblocking(true)?;
        wake_rx.set_nonblocking(true)?;
        let shared = Arc::new(Shared {
            queue: Mutex::new(VecDeque::with_capacity(capacity)),
            capacity,
            dropped: AtomicU64::new(0),
            wake_tx,
        });
        let handoff = Self {
            shared: shared.clone(),
            wake_rx,
            taken: VecDeque::with_capacity(capacity),
        };
        Ok((handoff, HandoffSender(shared)))
    }

    pub fn fd(&self) -> RawFd {
        self.wake_rx.as_raw_fd()
    }

    /// Items refused because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// The oldest waiting item, in the order they were pushed.
    pub fn pop(&mut self) -> Option<Vec<u8>> {
        if self.taken.is_empty() {
            self.refill();
        }
        if self.taken.is_empty() {
            // Nothing left: clear the wake-ups, then look once more, since an item
            // pushed in between may have had its wake-up cleared with them.
            let mut byte = [0u8; 1];
            while self.wake_rx.recv(&mut byte).is_ok() {}
            self.refill();
            if !self.taken.is_empty() {
                let _ = self.shared.wake_tx.send(&[1]);
            }
        }
        self.taken.pop_front()
    }

    fn refill(&mut self) {
        self.taken.extend(self.shared.lock().drain(..));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn readable(h: &Handoff) -> bool {
        let mut byte = [0u8; 1];
        // MSG_PEEK: look without taking the wake-up.
        let n = unsafe {
            libc::recv(
                h.fd(),
                byte.as_mut_ptr().cast(),
                1,
                libc::MSG_PEEK | libc::MSG_DONTWAIT,
            )
        };
        n > 0
    }

    #[test]
    fn items_come_in_order_and_the_descriptor_is_readable_until_all_are_taken() {
        let (mut h, tx) = Handoff::new(100).unwrap();
        assert!(!readable(&h));
        // Far more than a datagram socket's 10.
        for i in 0..50u8 {
            assert!(tx.push(vec![i]));
        }
        assert!(readable(&h));
        for i in 0..49u8 {
            assert_eq!(h.pop(), Some(vec![i]));
        }
        assert!(readable(&h), "one is still waiting");
        assert_eq!(h.pop(), Some(vec![49]));
        assert_eq!(h.pop(), None);
        assert!(!readable(&h));
        assert!(tx.push(vec![7]));
        assert!(readable(&h));
        assert_eq!(h.pop(), Some(vec![7]));
    }

    #[test]
    fn a_full_queue_drops_and_counts_the_newest() {
        let (mut h, tx) = Handoff::new(3).unwrap();
        let pushed: Vec<bool> = (0..5u8).map(|i| tx.push(vec![i])).collect();
        assert_eq!(pushed, [true, true, true, false, false]);
        assert_eq!(h.dropped(), 2);
        let got: Vec<Vec<u8>> = std::iter::from_fn(|| h.pop()).collect();
        assert_eq!(got, [vec![0], vec![1], vec![2]]);
    }

    #[test]
    fn a_producing_thread_loses_nothing_to_a_consumer_that_waits_on_the_descriptor() {
        let (mut h, tx) = Handoff::new(10_000).unwrap();
        let producer = std::thread::spawn(move || {
            for i in 0..5000u32 {
                assert!(tx.push(i.to_le_bytes().to_vec()));
                if i % 100 == 0 {
                    std::thread::yield_now();
                }
            }
        });
        let mut next = 0u32;
        while next < 5000 {
            let mut pfd = libc::pollfd {
                fd: h.fd(),
                events: libc::POLLIN,
                revents: 0,
            };
            // Every item must wake the consumer: a lost wake-up hangs here and
            // fails on the poll timeout.
            let ready = unsafe { libc::poll(&mut pfd, 1, 5000) };
            assert_eq!(ready, 1, "no wake-up with {next} of 5000 taken");
            // A few at a time, as a stage with a budget takes them.
            for _ in 0..7 {
                let Some(item) = h.pop() else { break };
                assert_eq!(u32::from_le_bytes(item.try_into().unwrap()), next);
                next += 1;
            }
        }
        producer.join().unwrap();
        assert_eq!(h.pop(), None);
    }
}
