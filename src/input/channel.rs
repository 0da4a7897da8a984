//! Raw events pushed from another thread (a network bridge, a benchmark's
//! injector): each event carries the instant it was sent, and the device
//! records how long each waited before the control loop read it — the
//! input-to-simulator latency, since the loop applies what it reads in the
//! same physics step.

use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use super::{RawDevice, RawEvent};

/// The sending end.
pub type EventSender = Sender<(Instant, RawEvent)>;

/// A device fed through a channel.
#[derive(Debug)]
pub struct ChannelDevice {
    rx: Receiver<(Instant, RawEvent)>,
    latencies_s: Arc<Mutex<Vec<f64>>>,
}

impl ChannelDevice {
    /// A device, its sender, and where the waits (seconds) are recorded.
    #[must_use]
    pub fn new() -> (Self, EventSender, Arc<Mutex<Vec<f64>>>) {
        let (tx, rx) = channel();
        let lat = Arc::new(Mutex::new(Vec::new()));
        (Self { rx, latencies_s: Arc::clone(&lat) }, tx, lat)
    }
}

impl RawDevice for ChannelDevice {
    fn describe(&self) -> String {
        "event channel".to_owned()
    }

    fn events(&mut self, _t_s: f64, out: &mut Vec<RawEvent>) {
        let now = Instant::now();
        let mut waits = Vec::new();
        for (sent, ev) in self.rx.try_iter() {
            waits.push(now.saturating_duration_since(sent).as_secs_f64());
            out.push(ev);
        }
        if !waits.is_empty()
            && let Ok(mut l) = self.latencies_s.lock()
        {
            l.extend(waits);
        }
    }
}
