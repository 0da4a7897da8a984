//! Networks in the `safetensors` format, which numpy, PyTorch and JAX
//! read: an 8-byte little-endian header length, a JSON header naming each
//! tensor's dtype, shape and byte range (and `__metadata__`, string to
//! string), then the tensors' bytes. Every tensor here is `F32`,
//! little-endian, row-major.

use std::collections::BTreeMap;
use std::path::Path;

/// One named tensor: its shape and its values, row-major.
pub type NamedTensor = (String, Vec<usize>, Vec<f32>);

/// The bytes of a `safetensors` file of `tensors` with `metadata`.
#[must_use]
pub fn encode(tensors: &[NamedTensor], metadata: &BTreeMap<String, String>) -> Vec<u8> {
    let mut header = serde_json::Map::new();
    if !metadata.is_empty() {
        header.insert("__metadata__".into(), serde_json::json!(metadata));
    }
    let mut offset = 0usize;
    for (name, shape, values) in tensors {
        let end = offset + 4 * values.len();
        header.insert(name.clone(), serde_json::json!({ "dtype": "F32", "shape": shape, "data_offsets": [offset, end] }));
        offset = end;
    }
    let mut json = serde_json::Value::Object(header).to_string().into_bytes();
    // Padded with spaces so that the data starts 8-byte aligned.
    while !json.len().is_multiple_of(8) {
        json.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + json.len() + offset);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    for (_, _, values) in tensors {
        for v in values {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Writes `tensors` to `path` atomically.
///
/// # Errors
/// When the file cannot be written.
pub fn write(path: &Path, tensors: &[NamedTensor], metadata: &BTreeMap<String, String>) -> Result<(), crate::dataset::DatasetError> {
    crate::dataset::store::write_atomic(path, &encode(tensors, metadata))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used, clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_header_names_each_tensor_s_bytes_and_the_data_is_aligned() {
        let t = vec![("a".to_owned(), vec![2, 1], vec![1.0, -2.0]), ("b".to_owned(), vec![1], vec![0.5])];
        let meta = BTreeMap::from([("method".to_owned(), "sac".to_owned())]);
        let bytes = encode(&t, &meta);
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        assert!((8 + n).is_multiple_of(8));
        let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
        assert_eq!(header["a"]["data_offsets"], serde_json::json!([0, 8]));
        assert_eq!(header["b"]["shape"], serde_json::json!([1]));
        assert_eq!(header["__metadata__"]["method"], "sac");
        let data = &bytes[8 + n..];
        assert_eq!(f32::from_le_bytes(data[4..8].try_into().unwrap()), -2.0);
        assert_eq!(data.len(), 12);
    }
}
