//! The streaming recorder every producer uses: frames are handed to a writer
//! thread as they happen (the caller never waits on disk), journalled, and
//! committed as a Parquet episode when the episode ends.

use std::collections::VecDeque;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use super::journal::{self, JournalBegin, JournalEnd};
use super::schema::{DatasetSpec, EpisodeMeta, EpisodeStart, Frame, rfc3339_utc};
use super::store::{DatasetError, Store};

/// The journal is flushed and synced at least this often while recording.
pub const JOURNAL_FLUSH_INTERVAL: Duration = Duration::from_millis(200);

/// What the writer thread reports back.
#[derive(Debug)]
pub enum RecorderEvent {
    /// An episode was committed.
    Saved(EpisodeMeta),
    /// The last episode was removed for re-recording.
    Removed(EpisodeMeta),
    /// The episode in progress was discarded.
    Discarded(u64),
    /// Something failed; the journal, if any, is kept for recovery.
    Error(DatasetError),
}

enum Msg {
    Begin(JournalBegin),
    Frame(Box<Frame>),
    End(String),
    Discard,
    RemoveLast(u64),
    Barrier(Sender<()>),
}

/// A recorder attached to one dataset folder.
#[derive(Debug)]
pub struct Recorder {
    root: PathBuf,
    obs_dim: usize,
    tx: Option<Sender<Msg>>,
    events: Receiver<RecorderEvent>,
    thread: Option<JoinHandle<()>>,
    next_index: u64,
    /// The index of the first episode this recorder began.
    first_index: u64,
    /// Episodes of this recorder committed, as its events reported them
    /// (less those removed again).
    committed: u64,
    current: Option<u64>,
    frames_in_episode: u64,
    /// One mark per call of [`Recorder::keep_up`] not yet passed by the writer.
    marks: VecDeque<Receiver<()>>,
}

impl Recorder {
    /// Opens (or creates) the dataset at `root` for recording. An existing
    /// dataset must match `spec`; episodes a crash interrupted are recovered.
    ///
    /// # Errors
    /// As [`Store::create_or_open`].
    pub fn open(root: &Path, spec: &DatasetSpec) -> Result<Self, DatasetError> {
        let store = Store::create_or_open(root, spec)?;
        let next_index = store.episodes().len() as u64;
        let (tx, rx) = mpsc::channel();
        let (etx, events) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("una-recorder".into())
            .spawn(move || writer(store, &rx, &etx))
            .map_err(|e| DatasetError::Recorder(format!("cannot start the writer thread: {e}")))?;
        Ok(Self {
            root: root.to_owned(),
            obs_dim: spec.observation_names.len(),
            tx: Some(tx),
            events,
            thread: Some(thread),
            next_index,
            first_index: next_index,
            committed: 0,
            current: None,
            frames_in_episode: 0,
            marks: VecDeque::new(),
        })
    }

    /// What is safe when a write failed (a full disk, say), for the end of
    /// its error message: the episodes committed (as the events polled so
    /// far reported them) are in the dataset, and what reached the disk of
    /// those this recorder began after them is in their journals, which the
    /// next open recovers.
    #[must_use]
    pub fn stopped_note(&self) -> String {
        let (saved, begun) = (self.committed, self.current.map_or(self.next_index, |i| i + 1).saturating_sub(self.first_index));
        let rest = match begun.saturating_sub(saved) {
            0 => String::new(),
            1 => ", and what reached the disk of the one episode begun after them is recovered from its journal when the dataset is next opened".to_owned(),
            n => format!(", and what reached the disk of the {n} episodes begun after them is recovered from their journals when the dataset is next opened"),
        };
        format!("recording stopped: {saved} episodes saved into {}{rest}", self.root.display())
    }

    /// The dataset folder.
    #[must_use]
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Index the next (or current) episode gets.
    #[must_use]
    pub fn next_index(&self) -> u64 {
        self.current.unwrap_or(self.next_index)
    }

    /// Whether an episode is open.
    #[must_use]
    pub fn in_episode(&self) -> bool {
        self.current.is_some()
    }

    fn send(&self, msg: Msg) -> Result<(), DatasetError> {
        self.tx.as_ref().and_then(|tx| tx.send(msg).ok()).ok_or_else(|| DatasetError::Recorder("the writer thread has stopped".into()))
    }

    /// Starts an episode; returns its index.
    ///
    /// # Errors
    /// When an episode is already open or the writer has stopped.
    pub fn begin_episode(&mut self, start: EpisodeStart) -> Result<u64, DatasetError> {
        if let Some(i) = self.current {
            return Err(DatasetError::Recorder(format!("episode {i} is still open")));
        }
        let now = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
        let index = self.next_index;
        self.send(Msg::Begin(JournalBegin { episode_index: index, start, start_time: rfc3339_utc(now) }))?;
        self.current = Some(index);
        self.frames_in_episode = 0;
        Ok(index)
    }

    /// Appends a frame to the open episode. Never waits on disk.
    ///
    /// # Errors
    /// When no episode is open, the frame has a non-finite value or the wrong
    /// observation length (the frame is not recorded), or the writer stopped.
    pub fn push(&mut self, frame: Frame) -> Result<(), DatasetError> {
        if self.current.is_none() {
            return Err(DatasetError::Recorder("push without an open episode".into()));
        }
        if frame.observation.len() != self.obs_dim {
            return Err(DatasetError::Recorder(format!(
                "frame {} has {} observation entries, the dataset {}",
                self.frames_in_episode,
                frame.observation.len(),
                self.obs_dim
            )));
        }
        if let Some(what) = non_finite(&frame) {
            return Err(DatasetError::Recorder(format!("frame {} has a non-finite value in {what}", self.frames_in_episode)));
        }
        self.send(Msg::Frame(Box::new(frame)))?;
        self.frames_in_episode += 1;
        Ok(())
    }

    /// Frames pushed to the open episode.
    #[must_use]
    pub fn frames_in_episode(&self) -> u64 {
        self.frames_in_episode
    }

    /// Ends the open episode with its outcome; the writer commits it.
    /// Returns its index. An episode without frames is discarded instead.
    ///
    /// # Errors
    /// When no episode is open or the writer stopped.
    pub fn end_episode(&mut self, outcome: &str) -> Result<u64, DatasetError> {
        let index = self.current.take().ok_or_else(|| DatasetError::Recorder("end without an open episode".into()))?;
        if self.frames_in_episode == 0 {
            self.send(Msg::Discard)?;
            return Ok(index);
        }
        self.send(Msg::End(outcome.to_owned()))?;
        self.next_index = index + 1;
        Ok(index)
    }

    /// Throws away the open episode.
    ///
    /// # Errors
    /// When no episode is open or the writer stopped.
    pub fn discard_episode(&mut self) -> Result<(), DatasetError> {
        self.current.take().ok_or_else(|| DatasetError::Recorder("discard without an open episode".into()))?;
        self.send(Msg::Discard)
    }

    /// Removes the last finished episode so that the next one takes its
    /// index (re-record). Discards an open episode first.
    ///
    /// # Errors
    /// When there is no finished episode or the writer stopped.
    pub fn rerecord_last(&mut self) -> Result<u64, DatasetError> {
        if self.current.is_some() {
            self.discard_episode()?;
        }
        let last = self.next_index.checked_sub(1).ok_or_else(|| DatasetError::Recorder("no episode to re-record".into()))?;
        self.send(Msg::RemoveLast(last))?;
        self.next_index = last;
        Ok(last)
    }

    /// For a producer faster than the disk (headless recording), called once
    /// per episode: waits until the writer has done everything asked before
    /// the last `behind` calls, so that at most that many calls' worth of
    /// frames wait in memory (without it, a long headless recording queues
    /// every frame it has not written yet). The writer still works while
    /// the producer makes the next `behind` episodes. The live loops never
    /// call it: they never wait on disk.
    ///
    /// # Errors
    /// When the writer thread has stopped.
    pub fn keep_up(&mut self, behind: usize) -> Result<(), DatasetError> {
        let (tx, rx) = mpsc::channel();
        self.send(Msg::Barrier(tx))?;
        self.marks.push_back(rx);
        while self.marks.len() > behind {
            if let Some(mark) = self.marks.pop_front() {
                mark.recv().map_err(|_| DatasetError::Recorder("the writer thread has stopped".into()))?;
            }
        }
        Ok(())
    }

    /// Events reported so far, without waiting.
    pub fn poll_events(&mut self) -> Vec<RecorderEvent> {
        let events: Vec<RecorderEvent> = self.events.try_iter().collect();
        for e in &events {
            match e {
                RecorderEvent::Saved(_) => self.committed += 1,
                RecorderEvent::Removed(_) => self.committed = self.committed.saturating_sub(1),
                RecorderEvent::Discarded(_) | RecorderEvent::Error(_) => {}
            }
        }
        events
    }

    /// Waits until the writer has done everything asked so far; returns the events.
    ///
    /// # Errors
    /// When the writer thread has stopped.
    pub fn sync(&mut self) -> Result<Vec<RecorderEvent>, DatasetError> {
        self.keep_up(0)?;
        Ok(self.poll_events())
    }

    /// Ends an open episode as `interrupted`, waits for the writer and stops
    /// it. Returns the events not yet polled; the first error, if any, is the `Err`.
    ///
    /// # Errors
    /// The first error the writer reported.
    pub fn finish(mut self) -> Result<Vec<RecorderEvent>, DatasetError> {
        if self.current.is_some() {
            self.end_episode("interrupted")?;
        }
        let events = self.sync()?;
        self.tx = None;
        if let Some(t) = self.thread.take() {
            t.join().map_err(|_| DatasetError::Recorder("the writer thread panicked".into()))?;
        }
        let mut ok = Vec::new();
        for e in events {
            match e {
                RecorderEvent::Error(err) => return Err(err),
                other => ok.push(other),
            }
        }
        Ok(ok)
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Closing the channel makes the writer flush the journal and stop; an
        // open episode stays in its journal and is recovered on the next open.
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn non_finite(f: &Frame) -> Option<&'static str> {
    let bad32 = |v: &[f32]| v.iter().any(|x| !x.is_finite());
    let bad64 = |v: &[f64]| v.iter().any(|x| !x.is_finite());
    if !f.timestamp_s.is_finite() {
        Some("timestamp")
    } else if bad32(&f.observation) {
        Some("observation.state")
    } else if bad32(&f.action) {
        Some("action")
    } else if f.action_human.is_some_and(|a| bad32(&a)) {
        Some("action.human")
    } else if f.action_ai.is_some_and(|a| bad32(&a)) {
        Some("action.ai")
    } else if !f.reward.is_finite() {
        Some("reward")
    } else if bad64(&f.vehicle) {
        Some("vehicle.state")
    } else if f.traffic.iter().any(|p| bad64(p)) {
        Some("traffic.pose")
    } else if f.raw_input.is_some_and(|r| bad32(&r)) {
        Some("input.raw")
    } else {
        None
    }
}

/// The episode being written.
struct Open {
    begin: JournalBegin,
    frames: Vec<Frame>,
    file: std::fs::File,
    path: PathBuf,
    pending: Vec<u8>,
    scratch: Vec<u8>,
    last_flush: Instant,
}

impl Open {
    fn flush(&mut self) -> Result<(), DatasetError> {
        let io = |e: std::io::Error| DatasetError::Io { path: self.path.clone(), message: e.to_string() };
        if !self.pending.is_empty() {
            self.file.write_all(&self.pending).map_err(io)?;
            self.pending.clear();
            self.file.sync_data().map_err(io)?;
        }
        self.last_flush = Instant::now();
        Ok(())
    }
}

fn writer(mut store: Store, rx: &Receiver<Msg>, events: &Sender<RecorderEvent>) {
    let mut open: Option<Open> = None;
    let report = |r: Result<Option<RecorderEvent>, DatasetError>| match r {
        Ok(Some(e)) => {
            let _ = events.send(e);
        }
        Ok(None) => {}
        Err(e) => {
            let _ = events.send(RecorderEvent::Error(e));
        }
    };
    loop {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(Msg::Begin(begin)) => report(begin_journal(&store, begin).map(|o| {
                open = Some(o);
                None
            })),
            Ok(Msg::Frame(frame)) => {
                if let Some(o) = open.as_mut() {
                    journal::encode_frame(&mut o.pending, &mut o.scratch, &frame);
                    o.frames.push(*frame);
                }
            }
            Ok(Msg::End(outcome)) => {
                if let Some(o) = open.take() {
                    report(commit(&mut store, o, &outcome).map(Some));
                }
            }
            Ok(Msg::Discard) => {
                if let Some(o) = open.take() {
                    let index = o.begin.episode_index;
                    drop(o.file);
                    report(
                        std::fs::remove_file(&o.path)
                            .map(|()| Some(RecorderEvent::Discarded(index)))
                            .map_err(|e| DatasetError::Io { path: o.path.clone(), message: e.to_string() }),
                    );
                }
            }
            Ok(Msg::RemoveLast(expected)) => {
                let last = store.episodes().last().map(|e| e.episode_index);
                if last == Some(expected) {
                    report(store.remove_last().map(|m| m.map(RecorderEvent::Removed)));
                } else {
                    report(Err(DatasetError::Recorder(format!("cannot re-record episode {expected}: the last saved episode is {last:?}"))));
                }
            }
            Ok(Msg::Barrier(done)) => {
                if let Some(o) = open.as_mut() {
                    report(o.flush().map(|()| None));
                }
                let _ = done.send(());
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                if let Some(o) = open.as_mut() {
                    report(o.flush().map(|()| None));
                }
                return;
            }
        }
        if let Some(o) = open.as_mut()
            && o.last_flush.elapsed() >= JOURNAL_FLUSH_INTERVAL
        {
            report(o.flush().map(|()| None));
        }
    }
}

fn begin_journal(store: &Store, begin: JournalBegin) -> Result<Open, DatasetError> {
    let path = store.journal_path(begin.episode_index);
    let dir = path.parent().unwrap_or(store.root()).to_owned();
    std::fs::create_dir_all(&dir).map_err(|e| DatasetError::Io { path: dir.clone(), message: e.to_string() })?;
    let file = std::fs::File::create(&path).map_err(|e| DatasetError::Io { path: path.clone(), message: e.to_string() })?;
    let mut o = Open {
        begin,
        frames: Vec::with_capacity(1024),
        file,
        path,
        pending: journal::MAGIC.to_vec(),
        scratch: Vec::new(),
        last_flush: Instant::now(),
    };
    journal::encode_begin(&mut o.pending, &o.begin);
    o.flush()?;
    std::fs::File::open(&dir).and_then(|d| d.sync_all()).map_err(|e| DatasetError::Io { path: dir, message: e.to_string() })?;
    Ok(o)
}

fn commit(store: &mut Store, mut o: Open, outcome: &str) -> Result<RecorderEvent, DatasetError> {
    journal::encode_end(&mut o.pending, &JournalEnd { outcome: outcome.to_owned() });
    o.flush()?;
    if outcome == "interrupted"
        && let Some(last) = o.frames.last_mut()
        && !last.terminated
    {
        last.truncated = true;
    }
    let meta = store.commit_episode(&o.begin, &o.frames, outcome, false)?;
    drop(o.file);
    std::fs::remove_file(&o.path).map_err(|e| DatasetError::Io { path: o.path.clone(), message: e.to_string() })?;
    Ok(RecorderEvent::Saved(meta))
}
