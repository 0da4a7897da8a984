//! TensorBoard's event files: the run's scalars (`events.out.tfevents.una`
//! in the run folder) for `tensorboard --logdir runs/`.
//!
//! The format is TensorFlow's record file of `Event` protocol buffers. Each
//! record is its length (u64, little-endian), the masked CRC-32C of those 8
//! bytes, the bytes of one `Event`, and their masked CRC-32C. The first
//! event names the file version (`brain.Event:2`); each later one holds a
//! `Summary` of one `simple_value` with its tag, at its environment step.
//! Only the fields written here are encoded and read back.

use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The event file's name in a run folder (TensorBoard takes any file whose
/// name holds `tfevents`).
pub const EVENTS_FILE: &str = "events.out.tfevents.una";

/// The Castagnoli CRC-32 of `data` (the checksum of TensorFlow's records).
#[must_use]
pub fn crc32c(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0x82F6_3B78 } else { crc >> 1 };
        }
    }
    !crc
}

/// The checksum as a record stores it: rotated and offset.
fn masked(crc: u32) -> u32 {
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// `data` framed as one record.
fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked(crc32c(&len)).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked(crc32c(data)).to_le_bytes());
    out
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A length-delimited field.
fn bytes_field(field: u32, data: &[u8], out: &mut Vec<u8>) {
    varint(u64::from(field << 3 | 2), out);
    varint(data.len() as u64, out);
    out.extend_from_slice(data);
}

/// An `Event` with its wall time and step, and either the file version or
/// one scalar.
fn event(wall_time: f64, step: u64, what: Option<(&str, f32)>) -> Vec<u8> {
    let mut e = vec![0x09];
    e.extend_from_slice(&wall_time.to_le_bytes());
    e.push(0x10);
    varint(step, &mut e);
    match what {
        None => bytes_field(3, b"brain.Event:2", &mut e),
        Some((tag, v)) => {
            let mut value = Vec::new();
            bytes_field(1, tag.as_bytes(), &mut value);
            value.push(0x15);
            value.extend_from_slice(&v.to_le_bytes());
            let mut summary = Vec::new();
            bytes_field(1, &value, &mut summary);
            bytes_field(5, &summary, &mut e);
        }
    }
    e
}

/// One scalar read back from an event file.
#[derive(Debug, Clone, PartialEq)]
pub struct Scalar {
    /// The environment step.
    pub step: u64,
    /// The tag (`train/return`).
    pub tag: String,
    /// The value.
    pub value: f32,
}

/// Reads a varint at `*at`.
fn read_varint(b: &[u8], at: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *b.get(*at)?;
        *at += 1;
        v |= u64::from(byte & 0x7f) << shift;
        if byte < 0x80 {
            return Some(v);
        }
    }
    None
}

/// The fields of a message as `(field, value, payload)`: a varint field
/// has its value and an empty payload, any other field value 0 and its
/// bytes.
fn fields(b: &[u8]) -> Option<Vec<(u32, u64, &[u8])>> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < b.len() {
        let key = read_varint(b, &mut at)?;
        let (field, wire) = (u32::try_from(key >> 3).ok()?, key & 7);
        match wire {
            0 => out.push((field, read_varint(b, &mut at)?, &b[at..at])),
            1 | 5 => {
                let n = if wire == 1 { 8 } else { 4 };
                out.push((field, 0, b.get(at..at + n)?));
                at += n;
            }
            2 => {
                let n = usize::try_from(read_varint(b, &mut at)?).ok()?;
                out.push((field, 0, b.get(at..at + n)?));
                at += n;
            }
            _ => return None,
        }
    }
    Some(out)
}

/// The step of an encoded `Event`, and its scalar if it holds one.
fn decode(e: &[u8]) -> Option<(u64, Option<(String, f32)>)> {
    let f = fields(e)?;
    let step = f.iter().find(|(n, _, _)| *n == 2).map_or(0, |(_, v, _)| *v);
    let scalar = f.iter().find(|(n, _, _)| *n == 5).and_then(|(_, _, summary)| {
        let value = fields(summary)?.into_iter().find(|(n, _, _)| *n == 1)?.2;
        let v = fields(value)?;
        let tag = String::from_utf8(v.iter().find(|(n, _, _)| *n == 1)?.2.to_vec()).ok()?;
        let x = v.iter().find(|(n, _, _)| *n == 2)?.2;
        Some((tag, f32::from_le_bytes(x.try_into().ok()?)))
    });
    Some((step, scalar))
}

/// One record of an event file: its bytes as framed, its step, its scalar.
type Record<'a> = (&'a [u8], u64, Option<(String, f32)>);

/// The events of a file's bytes, each with its bytes as framed, up to the
/// first record that is cut short or fails its checksum (the tail a kill
/// can leave).
fn records(bytes: &[u8]) -> Vec<Record<'_>> {
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(head) = bytes.get(at..at + 12) {
        let (len, len_crc) = (&head[..8], u32::from_le_bytes([head[8], head[9], head[10], head[11]]));
        if masked(crc32c(len)) != len_crc {
            break;
        }
        let Ok(n) = usize::try_from(u64::from_le_bytes(len.try_into().unwrap_or([0; 8]))) else { break };
        let Some(data) = bytes.get(at + 12..at + 12 + n) else { break };
        let Some(crc) = bytes.get(at + 12 + n..at + 16 + n) else { break };
        if masked(crc32c(data)) != u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]) {
            break;
        }
        let Some((step, scalar)) = decode(data) else { break };
        out.push((&bytes[at..at + 16 + n], step, scalar));
        at += 16 + n;
    }
    out
}

/// The scalars of an event file's bytes, in order.
#[must_use]
pub fn read_scalars(bytes: &[u8]) -> Vec<Scalar> {
    records(bytes).into_iter().filter_map(|(_, step, s)| s.map(|(tag, value)| Scalar { step, tag, value })).collect()
}

/// Appends scalars to a run's event file.
pub(in crate::train) struct EventWriter {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
}

fn unix_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

impl EventWriter {
    /// Opens `dir`'s event file: a new one, or for a resume at `resume_at`
    /// the events up to that step (written before the checkpoint), written
    /// aside and renamed over the file, then appended to.
    pub(in crate::train) fn create(dir: &Path, resume_at: Option<u64>) -> std::io::Result<Self> {
        let path = dir.join(EVENTS_FILE);
        let mut start = record(&event(unix_s(), 0, None));
        if let Some(step) = resume_at {
            let old = match std::fs::read(&path) {
                Ok(b) => b,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
                Err(e) => return Err(e),
            };
            for (framed, s, scalar) in records(&old) {
                if scalar.is_some() && s <= step {
                    start.extend_from_slice(framed);
                }
            }
            crate::dataset::store::write_atomic(&path, &start).map_err(std::io::Error::other)?;
            let file = std::fs::OpenOptions::new().append(true).open(&path)?;
            return Ok(Self { path, file: std::io::BufWriter::new(file) });
        }
        let mut file = std::fs::File::create(&path)?;
        file.write_all(&start)?;
        Ok(Self { path, file: std::io::BufWriter::new(file) })
    }

    /// The file.
    pub(in crate::train) fn path(&self) -> &Path {
        &self.path
    }

    /// Writes the finite ones of `scalars` at `step` and flushes.
    pub(in crate::train) fn write(&mut self, step: u64, scalars: &[(&str, f64)]) -> std::io::Result<()> {
        let now = unix_s();
        for (tag, v) in scalars.iter().filter(|(_, v)| v.is_finite()) {
            self.file.write_all(&record(&event(now, step, Some((tag, *v as f32)))))?;
        }
        self.file.flush()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used, clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_checksum_is_crc32c_and_records_read_back_to_a_cut() {
        assert_eq!(crc32c(b"123456789"), 0xE306_9283, "the Castagnoli check value");
        let mut bytes = record(&event(1.0, 0, None));
        bytes.extend(record(&event(2.0, 10, Some(("train/return", 1.5)))));
        bytes.extend(record(&event(3.0, 20, Some(("loss/critic", -0.25)))));
        let whole = read_scalars(&bytes);
        assert_eq!(
            whole,
            vec![Scalar { step: 10, tag: "train/return".into(), value: 1.5 }, Scalar { step: 20, tag: "loss/critic".into(), value: -0.25 }]
        );
        // A record cut short, or one whose bytes changed, ends the file there.
        assert_eq!(read_scalars(&bytes[..bytes.len() - 3]), whole[..1]);
        let mut bad = bytes.clone();
        let at = bad.len() - 6;
        bad[at] ^= 1;
        assert_eq!(read_scalars(&bad), whole[..1]);
    }

    #[test]
    fn a_resume_keeps_the_events_up_to_its_checkpoint_and_appends() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = EventWriter::create(dir.path(), None).unwrap();
        for step in [10, 20, 30] {
            w.write(step, &[("train/return", step as f64), ("loss/critic", f64::NAN)]).unwrap();
        }
        drop(w);
        // A kill after the checkpoint at 20 left the event of step 30.
        let mut w = EventWriter::create(dir.path(), Some(20)).unwrap();
        w.write(25, &[("train/return", 25.0)]).unwrap();
        let steps: Vec<u64> = read_scalars(&std::fs::read(w.path()).unwrap()).iter().map(|s| s.step).collect();
        assert_eq!(steps, [10, 20, 25], "NaN is left out, 30 is dropped");
    }
}
