//! Episode frames ↔ Arrow record batches ↔ Parquet bytes. Encoding and
//! decoding work on memory; the store does the file I/O.

use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{BooleanBuilder, FixedSizeListBuilder, Float32Builder, Float64Builder, Int64Builder, ListBuilder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int64Type};
use arrow_array::{Array, ArrayRef, FixedSizeListArray, RecordBatch};
use arrow_schema::DataType;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use super::error::{DatasetError, corrupt, io_err};
use super::schema::{Frame, arrow_schema};

/// Row indices of an episode file besides the frames themselves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EpisodeIndices {
    /// The episode's index.
    pub episode_index: u64,
    /// Global index of its first frame.
    pub first_index: u64,
    /// Its task index.
    pub task_index: u64,
}

/// A decoded episode file.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedEpisode {
    /// The `index` column.
    pub index: Vec<i64>,
    /// The `episode_index` column.
    pub episode_index: Vec<i64>,
    /// The `frame_index` column.
    pub frame_index: Vec<i64>,
    /// The `task_index` column.
    pub task_index: Vec<i64>,
    /// The frames.
    pub frames: Vec<Frame>,
    /// The episode's record (`meta/episodes.jsonl`'s line, as JSON) that
    /// the file carries in its key-value metadata, where it does.
    pub record: Option<String>,
}

/// The key of the file's key-value metadata that holds the episode's record.
pub const RECORD_KEY: &str = "una.episode";

fn fixed_f32(n: i32) -> FixedSizeListBuilder<Float32Builder> {
    FixedSizeListBuilder::new(Float32Builder::new(), n)
}

fn to_i64(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

/// Builds the record batch of an episode.
///
/// # Errors
/// When the frames disagree on the observation length (Arrow refuses the batch).
pub fn encode_batch(frames: &[Frame], ix: EpisodeIndices) -> Result<RecordBatch, arrow_schema::ArrowError> {
    let obs_dim = frames.first().map_or(0, |f| f.observation.len());
    let obs_dim_i32 = i32::try_from(obs_dim).unwrap_or(i32::MAX);
    let n = frames.len();
    let mut index = Int64Builder::with_capacity(n);
    let mut episode = Int64Builder::with_capacity(n);
    let mut frame_ix = Int64Builder::with_capacity(n);
    let mut timestamp = Float32Builder::with_capacity(n);
    let mut obs = fixed_f32(obs_dim_i32);
    let mut action = fixed_f32(2);
    let mut human = fixed_f32(2);
    let mut ai = fixed_f32(2);
    let mut intervention = BooleanBuilder::with_capacity(n);
    let mut reward = Float64Builder::with_capacity(n);
    let mut terminated = BooleanBuilder::with_capacity(n);
    let mut truncated = BooleanBuilder::with_capacity(n);
    let mut task = Int64Builder::with_capacity(n);
    let mut vehicle = FixedSizeListBuilder::new(Float64Builder::new(), 7);
    let mut traffic = ListBuilder::new(FixedSizeListBuilder::new(Float64Builder::new(), 3));
    let mut raw = fixed_f32(4);
    let opt_pair = |b: &mut FixedSizeListBuilder<Float32Builder>, v: &Option<[f32; 2]>| match v {
        Some(p) => {
            b.values().append_slice(p);
            b.append(true);
        }
        None => {
            b.values().append_slice(&[0.0, 0.0]);
            b.append(false);
        }
    };
    for (k, f) in frames.iter().enumerate() {
        let k = k as u64;
        index.append_value(to_i64(ix.first_index + k));
        episode.append_value(to_i64(ix.episode_index));
        frame_ix.append_value(to_i64(k));
        timestamp.append_value(f.timestamp_s);
        obs.values().append_slice(&f.observation);
        if f.observation.len() != obs_dim {
            // Pad so the builder stays consistent; the length check below reports it.
            return Err(arrow_schema::ArrowError::InvalidArgumentError(format!(
                "frame {k} has {} observation entries, the episode {obs_dim}",
                f.observation.len()
            )));
        }
        obs.append(true);
        action.values().append_slice(&f.action);
        action.append(true);
        opt_pair(&mut human, &f.action_human);
        opt_pair(&mut ai, &f.action_ai);
        intervention.append_value(f.intervention);
        reward.append_value(f.reward);
        terminated.append_value(f.terminated);
        truncated.append_value(f.truncated);
        task.append_value(to_i64(ix.task_index));
        vehicle.values().append_slice(&f.vehicle);
        vehicle.append(true);
        for pose in &f.traffic {
            traffic.values().values().append_slice(pose);
            traffic.values().append(true);
        }
        traffic.append(true);
        match &f.raw_input {
            Some(r) => {
                raw.values().append_slice(r);
                raw.append(true);
            }
            None => {
                raw.values().append_slice(&[0.0; 4]);
                raw.append(false);
            }
        }
    }
    let schema = arrow_schema(obs_dim_i32);
    // The builders' item fields are nullable by default; rebuild each list with
    // the schema's non-nullable item field so the batch matches the schema.
    let columns: Vec<ArrayRef> = vec![
        Arc::new(index.finish()),
        Arc::new(episode.finish()),
        Arc::new(frame_ix.finish()),
        Arc::new(timestamp.finish()),
        conform(obs.finish(), schema.field(4).data_type())?,
        conform(action.finish(), schema.field(5).data_type())?,
        conform(human.finish(), schema.field(6).data_type())?,
        conform(ai.finish(), schema.field(7).data_type())?,
        Arc::new(intervention.finish()),
        Arc::new(reward.finish()),
        Arc::new(terminated.finish()),
        Arc::new(truncated.finish()),
        Arc::new(task.finish()),
        conform(vehicle.finish(), schema.field(13).data_type())?,
        conform_traffic(traffic.finish(), schema.field(14).data_type())?,
        conform(raw.finish(), schema.field(15).data_type())?,
    ];
    RecordBatch::try_new(schema, columns)
}

fn conform(a: FixedSizeListArray, target: &DataType) -> Result<ArrayRef, arrow_schema::ArrowError> {
    let DataType::FixedSizeList(field, n) = target else {
        return Err(arrow_schema::ArrowError::SchemaError("expected a fixed-size list".into()));
    };
    let (_, _, values, nulls) = a.into_parts();
    Ok(Arc::new(FixedSizeListArray::try_new(Arc::clone(field), *n, values, nulls)?))
}

fn conform_traffic(a: arrow_array::ListArray, target: &DataType) -> Result<ArrayRef, arrow_schema::ArrowError> {
    let DataType::List(field) = target else {
        return Err(arrow_schema::ArrowError::SchemaError("expected a list".into()));
    };
    let (_, offsets, values, nulls) = a.into_parts();
    let inner = values
        .as_any()
        .downcast_ref::<FixedSizeListArray>()
        .cloned()
        .ok_or_else(|| arrow_schema::ArrowError::SchemaError("traffic items are not fixed-size lists".into()))?;
    let inner = conform(inner, field.data_type())?;
    Ok(Arc::new(arrow_array::ListArray::try_new(Arc::clone(field), offsets, inner, nulls)?))
}

/// Why an episode could not be encoded as Parquet or decoded from it (the
/// store names the file).
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// Arrow refused the data.
    #[error(transparent)]
    Arrow(#[from] arrow_schema::ArrowError),
    /// Parquet refused the data or the bytes.
    #[error(transparent)]
    Parquet(#[from] parquet::errors::ParquetError),
    /// A column is missing.
    #[error("column '{0}' is missing")]
    Missing(String),
    /// A column has another type.
    #[error("column '{column}' is not {expected}")]
    Type {
        /// The column.
        column: String,
        /// The type it should have (`int64`, `a fixed-size list`, …).
        expected: &'static str,
    },
    /// A list column's width is not a size.
    #[error("column '{0}' has a bad width")]
    BadWidth(String),
    /// A list column has another width.
    #[error("column '{column}' has width {width}, expected {expected}")]
    Width {
        /// The column.
        column: String,
        /// Its width.
        width: usize,
        /// The schema's.
        expected: usize,
    },
    /// A list column's items have another type.
    #[error("column '{0}' has the wrong item type")]
    ItemType(String),
    /// A column that is never null holds a null.
    #[error("column '{column}' holds a null at row {row}, and it is never null")]
    Null {
        /// The column.
        column: &'static str,
        /// The row.
        row: usize,
    },
    /// The items of `traffic.pose` have another type.
    #[error("traffic.pose items are not {0}")]
    TrafficItems(&'static str),
}

/// [`CodecError::Type`] for `column`.
fn not(column: &str, expected: &'static str) -> CodecError {
    CodecError::Type { column: column.to_owned(), expected }
}

/// Encodes an episode as Parquet bytes (Snappy-compressed).
///
/// # Errors
/// When Arrow or Parquet refuse the data.
pub fn encode_parquet(frames: &[Frame], ix: EpisodeIndices, record: Option<&str>) -> Result<Vec<u8>, CodecError> {
    let batch = encode_batch(frames, ix)?;
    let kv = record.map(|r| vec![KeyValue::new(RECORD_KEY.to_owned(), r.to_owned())]);
    let props = WriterProperties::builder().set_compression(Compression::SNAPPY).set_key_value_metadata(kv).build();
    let mut buf = Vec::with_capacity(64 * 1024);
    let mut w = ArrowWriter::try_new(&mut buf, batch.schema(), Some(props))?;
    w.write(&batch)?;
    w.close()?;
    Ok(buf)
}

fn column<'a>(batch: &'a RecordBatch, name: &str) -> Result<&'a ArrayRef, CodecError> {
    batch.column_by_name(name).ok_or_else(|| CodecError::Missing(name.to_owned()))
}

fn i64_col(batch: &RecordBatch, name: &str) -> Result<Vec<i64>, CodecError> {
    let c = column(batch, name)?;
    let a = c.as_primitive_opt::<Int64Type>().ok_or_else(|| not(name, "int64"))?;
    Ok(a.values().to_vec())
}

fn bool_col(batch: &RecordBatch, name: &str) -> Result<Vec<bool>, CodecError> {
    let c = column(batch, name)?;
    let a = c.as_boolean_opt().ok_or_else(|| not(name, "bool"))?;
    Ok((0..a.len()).map(|i| a.value(i)).collect())
}

/// A fixed-size list column: width, flat values, validity per row.
type FixedColumn<T> = (usize, Vec<T>, Vec<bool>);

/// Reads a fixed-size list column.
fn fixed_col<T: arrow_array::ArrowPrimitiveType>(
    batch: &RecordBatch,
    name: &str,
    width: Option<usize>,
) -> Result<FixedColumn<T::Native>, CodecError> {
    let c = column(batch, name)?;
    let list = c.as_fixed_size_list_opt().ok_or_else(|| not(name, "a fixed-size list"))?;
    let w = usize::try_from(list.value_length()).map_err(|_| CodecError::BadWidth(name.to_owned()))?;
    if let Some(expected) = width
        && w != expected
    {
        return Err(CodecError::Width { column: name.to_owned(), width: w, expected });
    }
    let values = list.values().as_primitive_opt::<T>().ok_or_else(|| CodecError::ItemType(name.to_owned()))?;
    let valid = (0..list.len()).map(|i| list.is_valid(i)).collect();
    let offset = list.offset() * w;
    Ok((w, values.values()[offset..offset + list.len() * w].to_vec(), valid))
}

fn pair(v: &[f32], i: usize) -> [f32; 2] {
    [v[2 * i], v[2 * i + 1]]
}

/// The columns that are never null (`action.human`, `action.ai` and
/// `input.raw` are where a frame has none).
const NOT_NULL: [&str; 13] = [
    "index",
    "episode_index",
    "frame_index",
    "task_index",
    "timestamp",
    "reward",
    "intervention",
    "terminated",
    "truncated",
    "observation.state",
    "action",
    "vehicle.state",
    "traffic.pose",
];

/// Refuses a null in a column that is never null (a row, or a value
/// inside a row's list), naming the column and the row.
fn check_not_null(batch: &RecordBatch) -> Result<(), CodecError> {
    for name in NOT_NULL {
        let c = column(batch, name)?;
        let inner = c.as_fixed_size_list_opt().map(|l| (l.values().clone(), l.value_length().max(1) as usize));
        let row =
            (0..c.len()).find(|&i| c.is_null(i)).or_else(|| inner.and_then(|(v, w)| (0..v.len()).find(|&k| v.is_null(k)).map(|k| k / w)));
        if let Some(row) = row {
            return Err(CodecError::Null { column: name, row });
        }
    }
    Ok(())
}

/// Decodes one record batch.
///
/// # Errors
/// When a column is missing or has the wrong type or shape.
pub fn decode_batch(batch: &RecordBatch) -> Result<DecodedEpisode, CodecError> {
    let n = batch.num_rows();
    check_not_null(batch)?;
    let index = i64_col(batch, "index")?;
    let episode_index = i64_col(batch, "episode_index")?;
    let frame_index = i64_col(batch, "frame_index")?;
    let task_index = i64_col(batch, "task_index")?;
    let ts = column(batch, "timestamp")?.as_primitive_opt::<Float32Type>().ok_or_else(|| not("timestamp", "float32"))?.values().to_vec();
    let reward = column(batch, "reward")?.as_primitive_opt::<Float64Type>().ok_or_else(|| not("reward", "float64"))?.values().to_vec();
    let intervention = bool_col(batch, "intervention")?;
    let terminated = bool_col(batch, "terminated")?;
    let truncated = bool_col(batch, "truncated")?;
    let (obs_w, obs, _) = fixed_col::<Float32Type>(batch, "observation.state", None)?;
    let (_, action, _) = fixed_col::<Float32Type>(batch, "action", Some(2))?;
    let (_, human, human_ok) = fixed_col::<Float32Type>(batch, "action.human", Some(2))?;
    let (_, ai, ai_ok) = fixed_col::<Float32Type>(batch, "action.ai", Some(2))?;
    let (_, vehicle, _) = fixed_col::<Float64Type>(batch, "vehicle.state", Some(7))?;
    let (_, raw, raw_ok) = fixed_col::<Float32Type>(batch, "input.raw", Some(4))?;
    let traffic = column(batch, "traffic.pose")?.as_list_opt::<i32>().ok_or_else(|| not("traffic.pose", "a list"))?;
    let mut frames = Vec::with_capacity(n);
    for i in 0..n {
        let cars = traffic.value(i);
        let cars = cars.as_fixed_size_list_opt().ok_or(CodecError::TrafficItems("fixed-size lists"))?;
        let cv = cars.values().as_primitive_opt::<Float64Type>().ok_or(CodecError::TrafficItems("float64"))?;
        let base = cars.offset() * 3;
        let traffic_poses =
            (0..cars.len()).map(|k| [cv.value(base + 3 * k), cv.value(base + 3 * k + 1), cv.value(base + 3 * k + 2)]).collect();
        let mut veh = [0.0; 7];
        veh.copy_from_slice(&vehicle[7 * i..7 * i + 7]);
        frames.push(Frame {
            timestamp_s: ts[i],
            observation: obs[obs_w * i..obs_w * (i + 1)].to_vec(),
            action: pair(&action, i),
            action_human: human_ok[i].then(|| pair(&human, i)),
            action_ai: ai_ok[i].then(|| pair(&ai, i)),
            intervention: intervention[i],
            reward: reward[i],
            terminated: terminated[i],
            truncated: truncated[i],
            vehicle: veh,
            traffic: traffic_poses,
            raw_input: raw_ok[i].then(|| [raw[4 * i], raw[4 * i + 1], raw[4 * i + 2], raw[4 * i + 3]]),
        });
    }
    Ok(DecodedEpisode { index, episode_index, frame_index, task_index, frames, record: None })
}

/// Decodes a Parquet file's bytes.
///
/// # Errors
/// When the bytes are not a Parquet file of this schema.
pub fn decode_parquet(bytes: bytes::Bytes) -> Result<DecodedEpisode, CodecError> {
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes)?;
    let record = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .and_then(|kv| kv.iter().find(|k| k.key == RECORD_KEY))
        .and_then(|k| k.value.clone());
    let reader = builder.build()?;
    let mut out = DecodedEpisode { index: vec![], episode_index: vec![], frame_index: vec![], task_index: vec![], frames: vec![], record };
    for batch in reader {
        let batch = batch?;
        let d = decode_batch(&batch)?;
        out.index.extend(d.index);
        out.episode_index.extend(d.episode_index);
        out.frame_index.extend(d.frame_index);
        out.task_index.extend(d.task_index);
        out.frames.extend(d.frames);
    }
    Ok(out)
}

/// Reads and decodes a Parquet episode file, checking its schema.
///
/// # Errors
/// [`DatasetError::Io`] or [`DatasetError::Corrupt`] naming the file.
pub fn read_parquet(path: &Path) -> Result<DecodedEpisode, DatasetError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    decode_parquet_file(path, bytes)
}

/// Decodes the bytes of the Parquet episode file at `path`.
pub(super) fn decode_parquet_file(path: &Path, bytes: Vec<u8>) -> Result<DecodedEpisode, DatasetError> {
    // The Parquet reader may panic on some malformed inputs; contain that to
    // a typed error naming the file.
    let decoded = std::panic::catch_unwind(|| decode_parquet(bytes::Bytes::from(bytes)))
        .map_err(|_| corrupt(path, "the Parquet reader failed on this file"))?
        .map_err(|e| corrupt(path, e.to_string()))?;
    Ok(decoded)
}
