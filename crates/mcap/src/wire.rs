//! Minimal protobuf wire-format encoding for the per-configuration batch.
//!
//! The batch's fields depend on the engine's measure list, so there is no static prost type
//! for it. prost's own `encoding` module is `#[doc(hidden)]` (not a stable API), and a packed
//! field is just a length-prefixed run of values, so the few primitives needed live here.

/// Wire type of varint-encoded scalars.
const VARINT: u32 = 0;
/// Wire type of length-delimited records (packed repeated fields).
const LEN: u32 = 2;

/// Appends `v` as a base-128 varint.
pub(crate) fn put_varint(buf: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        buf.push((v as u8) | 0x80);
        v >>= 7;
    }
    buf.push(v as u8);
}

/// Number of bytes `put_varint` writes for `v`.
pub(crate) fn varint_len(v: u64) -> usize {
    // 1 byte per started group of 7 bits; 0 still takes one byte.
    (64 - (v | 1).leading_zeros() as usize).div_ceil(7)
}

fn put_key(buf: &mut Vec<u8>, field: u32, wire_type: u32) {
    put_varint(buf, u64::from((field << 3) | wire_type));
}

fn key_len(field: u32) -> usize {
    varint_len(u64::from(field << 3))
}

/// Encodes a proto3 `uint32` scalar; the default 0 is omitted, as proto3 requires.
pub(crate) fn put_uint32(buf: &mut Vec<u8>, field: u32, v: u32) {
    if v != 0 {
        put_key(buf, field, VARINT);
        put_varint(buf, u64::from(v));
    }
}

/// Encoded size of [`put_uint32`].
pub(crate) fn uint32_len(field: u32, v: u32) -> usize {
    if v == 0 {
        0
    } else {
        key_len(field) + varint_len(u64::from(v))
    }
}

/// Encodes a packed `repeated double`; an empty slice is omitted.
pub(crate) fn put_packed_f64(buf: &mut Vec<u8>, field: u32, values: &[f64]) {
    if values.is_empty() {
        return;
    }
    put_key(buf, field, LEN);
    put_varint(buf, (values.len() * 8) as u64);
    buf.reserve(values.len() * 8);
    for v in values {
        buf.extend_from_slice(&v.to_le_bytes());
    }
}

/// Encoded size of [`put_packed_f64`].
pub(crate) fn packed_f64_len(field: u32, values: &[f64]) -> usize {
    if values.is_empty() {
        return 0;
    }
    let body = values.len() * 8;
    key_len(field) + varint_len(body as u64) + body
}

/// Encodes a packed `repeated uint64`/`uint32` (both are varints on the wire); an empty slice
/// is omitted.
pub(crate) fn put_packed_varint<T: Copy + Into<u64>>(buf: &mut Vec<u8>, field: u32, values: &[T]) {
    if values.is_empty() {
        return;
    }
    put_key(buf, field, LEN);
    let body: usize = values.iter().map(|&v| varint_len(v.into())).sum();
    put_varint(buf, body as u64);
    for &v in values {
        put_varint(buf, v.into());
    }
}

/// Encoded size of [`put_packed_varint`].
pub(crate) fn packed_varint_len<T: Copy + Into<u64>>(field: u32, values: &[T]) -> usize {
    if values.is_empty() {
        return 0;
    }
    let body: usize = values.iter().map(|&v| varint_len(v.into())).sum();
    key_len(field) + varint_len(body as u64) + body
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varint_lengths_match_encoding() {
        for v in [0u64, 1, 127, 128, 16_383, 16_384, u32::MAX as u64, u64::MAX] {
            let mut buf = Vec::new();
            put_varint(&mut buf, v);
            assert_eq!(buf.len(), varint_len(v), "value {v}");
        }
    }
}
