//! Minimal protobuf wire-format encoding for the per-configuration batch.
//!
//! The batch's fields depend on the engine's measure list, so there is no static prost type
//! for it. prost's own `encoding` module is `#[doc(hidden)]` (not a stable API), and a packed
//! field is just a length-prefixed run of values, so the few primitives needed live here.

/// Wire type of varint-encoded scalars.
pub(crate) const VARINT: u32 = 0;
/// Wire type of length-delimited records (packed repeated fields).
pub(crate) const LEN: u32 = 2;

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

/// Reads the wire format back, every length checked.
pub(crate) struct Reader<'a> {
    bytes: &'a [u8],
}

impl<'a> Reader<'a> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Self { bytes }
    }

    pub(crate) fn varint(&mut self) -> Result<u64, String> {
        let mut v = 0u64;
        for (i, &b) in self.bytes.iter().enumerate().take(10) {
            v |= ((b & 0x7f) as u64) << (7 * i);
            if b & 0x80 == 0 {
                self.bytes = &self.bytes[i + 1..];
                return Ok(v);
            }
        }
        Err("a truncated or over-long varint".to_owned())
    }

    /// The next field's number and wire type, or `None` at the end.
    pub(crate) fn key(&mut self) -> Result<Option<(u32, u32)>, String> {
        if self.bytes.is_empty() {
            return Ok(None);
        }
        let k = self.varint()?;
        Ok(Some(((k >> 3) as u32, (k & 7) as u32)))
    }

    fn body(&mut self) -> Result<&'a [u8], String> {
        let n = self.varint()?;
        let n = usize::try_from(n)
            .ok()
            .filter(|&n| n <= self.bytes.len())
            .ok_or("a field longer than the message")?;
        let (head, rest) = self.bytes.split_at(n);
        self.bytes = rest;
        Ok(head)
    }

    pub(crate) fn packed_varints<T>(
        &mut self,
        out: &mut Vec<T>,
        conv: impl Fn(u64) -> T,
    ) -> Result<(), String> {
        let mut inner = Reader::new(self.body()?);
        while !inner.bytes.is_empty() {
            out.push(conv(inner.varint()?));
        }
        Ok(())
    }

    pub(crate) fn packed_f64s(&mut self, out: &mut Vec<f64>) -> Result<(), String> {
        let body = self.body()?;
        if body.len() % 8 != 0 {
            return Err("a packed double field of a length not a multiple of 8".to_owned());
        }
        out.extend(
            body.chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8"))),
        );
        Ok(())
    }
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
