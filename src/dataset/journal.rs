//! The journal of the episode being recorded: an append-only file of
//! CRC-framed records, so that a crash at any byte leaves a readable prefix.
//!
//! File: the magic `UNAJRNL1`, then records `[kind: u8][len: u32 LE][crc32: u32 LE][payload]`.
//! Kinds: `B` begin (JSON [`JournalBegin`]), `F` frame (binary, below), `E` end
//! (JSON [`JournalEnd`]). Reading stops at the first record that is short or
//! fails its checksum: that is where the writer was interrupted.
//!
//! Frame payload, little-endian: timestamp f32; observation length u16 and
//! its f32s; action 2×f32; flags u8 (1 human, 2 ai, 4 intervention,
//! 8 terminated, 16 truncated, 32 raw input); human 2×f32 and ai 2×f32 when
//! flagged; reward f64; vehicle 7×f64; traffic count u16 and 3×f64 each; raw
//! input 4×f32 when flagged. Values round-trip bit for bit.

use serde::{Deserialize, Serialize};

use super::schema::{EpisodeStart, Frame};

/// First bytes of every journal.
pub const MAGIC: &[u8; 8] = b"UNAJRNL1";

/// The begin record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JournalBegin {
    /// Index the episode will have.
    pub episode_index: u64,
    /// What the producer said.
    pub start: EpisodeStart,
    /// Wall-clock start, RFC 3339.
    pub start_time: String,
}

/// The end record: the producer finished the episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JournalEnd {
    /// The outcome.
    pub outcome: String,
}

/// Everything readable from a journal.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JournalContents {
    /// The begin record, if it was written whole.
    pub begin: Option<JournalBegin>,
    /// The frames written whole.
    pub frames: Vec<Frame>,
    /// The end record, if the episode was finished.
    pub end: Option<JournalEnd>,
    /// Bytes after the last whole record (an interrupted write).
    pub torn_bytes: usize,
}

fn put_record(out: &mut Vec<u8>, kind: u8, payload: &[u8]) {
    out.push(kind);
    out.extend_from_slice(&u32::try_from(payload.len()).unwrap_or(u32::MAX).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out.extend_from_slice(payload);
}

/// Appends a begin record.
pub fn encode_begin(out: &mut Vec<u8>, begin: &JournalBegin) {
    let json = serde_json::to_vec(begin).unwrap_or_default();
    put_record(out, b'B', &json);
}

/// Appends an end record.
pub fn encode_end(out: &mut Vec<u8>, end: &JournalEnd) {
    let json = serde_json::to_vec(end).unwrap_or_default();
    put_record(out, b'E', &json);
}

/// Appends a frame record; `scratch` is reused between calls.
pub fn encode_frame(out: &mut Vec<u8>, scratch: &mut Vec<u8>, f: &Frame) {
    let p = scratch;
    p.clear();
    p.extend_from_slice(&f.timestamp_s.to_le_bytes());
    p.extend_from_slice(&u16::try_from(f.observation.len()).unwrap_or(u16::MAX).to_le_bytes());
    for v in &f.observation {
        p.extend_from_slice(&v.to_le_bytes());
    }
    for v in f.action {
        p.extend_from_slice(&v.to_le_bytes());
    }
    let flags = u8::from(f.action_human.is_some())
        | (u8::from(f.action_ai.is_some()) << 1)
        | (u8::from(f.intervention) << 2)
        | (u8::from(f.terminated) << 3)
        | (u8::from(f.truncated) << 4)
        | (u8::from(f.raw_input.is_some()) << 5);
    p.push(flags);
    for a in [f.action_human, f.action_ai].into_iter().flatten() {
        for v in a {
            p.extend_from_slice(&v.to_le_bytes());
        }
    }
    p.extend_from_slice(&f.reward.to_le_bytes());
    for v in f.vehicle {
        p.extend_from_slice(&v.to_le_bytes());
    }
    p.extend_from_slice(&u16::try_from(f.traffic.len()).unwrap_or(u16::MAX).to_le_bytes());
    for pose in &f.traffic {
        for v in pose {
            p.extend_from_slice(&v.to_le_bytes());
        }
    }
    if let Some(r) = f.raw_input {
        for v in r {
            p.extend_from_slice(&v.to_le_bytes());
        }
    }
    put_record(out, b'F', p);
}

struct Cursor<'a> {
    b: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let s = self.b.get(self.at..self.at + N)?;
        self.at += N;
        s.try_into().ok()
    }
    fn f32(&mut self) -> Option<f32> {
        self.take::<4>().map(f32::from_le_bytes)
    }
    fn f64(&mut self) -> Option<f64> {
        self.take::<8>().map(f64::from_le_bytes)
    }
    fn u16(&mut self) -> Option<u16> {
        self.take::<2>().map(u16::from_le_bytes)
    }
    fn pair(&mut self) -> Option<[f32; 2]> {
        Some([self.f32()?, self.f32()?])
    }
}

fn decode_frame(payload: &[u8]) -> Option<Frame> {
    let mut c = Cursor { b: payload, at: 0 };
    let timestamp_s = c.f32()?;
    let n = c.u16()?;
    let observation = (0..n).map(|_| c.f32()).collect::<Option<Vec<_>>>()?;
    let action = c.pair()?;
    let flags = c.take::<1>()?[0];
    let action_human = if flags & 1 != 0 { Some(c.pair()?) } else { None };
    let action_ai = if flags & 2 != 0 { Some(c.pair()?) } else { None };
    let reward = c.f64()?;
    let mut vehicle = [0.0; 7];
    for v in &mut vehicle {
        *v = c.f64()?;
    }
    let cars = c.u16()?;
    let traffic = (0..cars).map(|_| Some([c.f64()?, c.f64()?, c.f64()?])).collect::<Option<Vec<_>>>()?;
    let raw_input = if flags & 32 != 0 { Some([c.f32()?, c.f32()?, c.f32()?, c.f32()?]) } else { None };
    (c.at == payload.len()).then_some(Frame {
        timestamp_s,
        observation,
        action,
        action_human,
        action_ai,
        intervention: flags & 4 != 0,
        reward,
        terminated: flags & 8 != 0,
        truncated: flags & 16 != 0,
        vehicle,
        traffic,
        raw_input,
    })
}

/// Reads whatever whole records a journal holds. Never fails: a damaged
/// tail is reported as torn bytes; a file without the magic holds nothing.
#[must_use]
pub fn decode(bytes: &[u8]) -> JournalContents {
    let mut out = JournalContents::default();
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        out.torn_bytes = bytes.len();
        return out;
    }
    let mut at = MAGIC.len();
    while at < bytes.len() {
        let Some(head) = bytes.get(at..at + 9) else { break };
        let kind = head[0];
        let len = u32::from_le_bytes([head[1], head[2], head[3], head[4]]) as usize;
        let crc = u32::from_le_bytes([head[5], head[6], head[7], head[8]]);
        let Some(payload) = bytes.get(at + 9..at + 9 + len) else { break };
        if crc32fast::hash(payload) != crc {
            break;
        }
        let ok = match kind {
            b'B' => serde_json::from_slice(payload).map(|b| out.begin = Some(b)).is_ok(),
            b'F' => decode_frame(payload).map(|f| out.frames.push(f)).is_some(),
            b'E' => serde_json::from_slice(payload).map(|e| out.end = Some(e)).is_ok(),
            _ => false,
        };
        if !ok {
            break;
        }
        at += 9 + len;
    }
    out.torn_bytes = bytes.len() - at;
    out
}

/// Folder of the journals.
pub const JOURNAL_DIR: &str = ".journal";

/// The file name of an episode's journal.
pub(super) fn journal_name(episode_index: u64) -> String {
    format!("episode_{episode_index:06}.journal")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::schema::EpisodeKind;

    fn frame(k: usize) -> Frame {
        Frame {
            timestamp_s: k as f32 * 0.05,
            observation: vec![0.1, -2.5, f32::MIN_POSITIVE, k as f32],
            action: [0.25, -1.0],
            action_human: k.is_multiple_of(2).then_some([0.5, 0.5]),
            action_ai: None,
            intervention: k.is_multiple_of(3),
            reward: 0.123_456_789_012_345,
            terminated: false,
            truncated: k == 4,
            vehicle: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
            traffic: vec![[1.5, 2.5, 3.5]; k],
            raw_input: (k % 2 == 1).then_some([0.1, 0.2, 0.3, 0.4]),
        }
    }

    fn journal(frames: usize, end: bool) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        let start = EpisodeStart { driver: "steady".into(), scenario: "t1-straight".into(), seed: 3, kind: EpisodeKind::Demonstration };
        encode_begin(&mut out, &JournalBegin { episode_index: 2, start, start_time: "2026-12-14T00:00:00Z".into() });
        let mut scratch = Vec::new();
        for k in 0..frames {
            encode_frame(&mut out, &mut scratch, &frame(k));
        }
        if end {
            encode_end(&mut out, &JournalEnd { outcome: "success".into() });
        }
        out
    }

    #[test]
    fn round_trips_bit_for_bit() {
        let c = decode(&journal(5, true));
        assert_eq!(c.frames, (0..5).map(frame).collect::<Vec<_>>());
        assert_eq!(c.begin.map(|b| b.episode_index), Some(2));
        assert_eq!(c.end.map(|e| e.outcome), Some("success".into()));
        assert_eq!(c.torn_bytes, 0);
    }

    #[test]
    fn every_truncation_point_yields_a_clean_prefix() {
        let full = journal(5, true);
        let mut last_frames = 0;
        for cut in 0..full.len() {
            let c = decode(&full[..cut]);
            assert!(c.frames.len() >= last_frames, "frames never disappear as the file grows");
            last_frames = c.frames.len();
            for (k, f) in c.frames.iter().enumerate() {
                assert_eq!(f, &frame(k));
            }
            assert!(c.end.is_none());
        }
    }

    #[test]
    fn a_flipped_byte_stops_reading_there() {
        let mut j = journal(5, false);
        let at = j.len() - 10;
        j[at] ^= 0xff;
        let c = decode(&j);
        assert_eq!(c.frames.len(), 4);
        assert!(c.torn_bytes > 0);
        assert!(decode(b"garbage that is not a journal").frames.is_empty());
    }
}
