//! The per-configuration channel: columnar batches with a runtime-built protobuf schema.

use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};

use crate::wire;

/// Fully qualified protobuf name of the batch message, used as the MCAP schema name.
pub const CONFIGURATION_BATCH_SCHEMA: &str = "wsmap.ConfigurationBatch";

/// Name of the `.proto` file inside the schema's `FileDescriptorSet`.
const PROTO_FILE: &str = "wsmap/configuration_batch.proto";

/// Field number of `repeated uint64 index`.
pub const FIELD_INDEX: u32 = 1;
/// Field number of `uint32 dim_q`.
pub const FIELD_DIM_Q: u32 = 2;
/// Field number of `repeated double q`.
pub const FIELD_Q: u32 = 3;
/// Field number of `uint32 dim_sigma`.
pub const FIELD_DIM_SIGMA: u32 = 4;
/// Field number of `repeated double sigma`.
pub const FIELD_SIGMA: u32 = 5;
/// Field number of `repeated uint32 flags`.
pub const FIELD_FLAGS: u32 = 6;
/// Field number of `repeated uint32 case`.
pub const FIELD_CASE: u32 = 7;
/// Field number of `repeated uint32 singularity_type`.
pub const FIELD_SINGULARITY_TYPE: u32 = 8;
/// Field number of the first measure; measure `i` of the layout gets `FIRST_MEASURE_FIELD + i`.
/// Numbers 9..=15 are reserved for future fixed fields.
pub const FIRST_MEASURE_FIELD: u32 = 16;

/// Names of the fixed fields; measure names must not collide with them.
const FIXED_FIELDS: [&str; 8] = [
    "index",
    "dim_q",
    "q",
    "dim_sigma",
    "sigma",
    "flags",
    "case",
    "singularity_type",
];

/// Shape of the per-configuration records of one channel, fixed at channel creation.
///
/// The measure list is the engine's choice (e.g. `["yoshikawa", "inv_condition",
/// "sigma_min"]`); each becomes a `repeated double` field numbered
/// [`FIRST_MEASURE_FIELD`]` + i` in list order, so the same list always yields the same schema.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigurationLayout {
    /// Joint values per configuration (columns of `q`).
    pub dim_q: u32,
    /// Singular values per configuration (columns of `sigma`).
    pub dim_sigma: u32,
    /// Measure names, in field order. Each must be a protobuf identifier
    /// (`[A-Za-z_][A-Za-z0-9_]*`), unique, and not one of the fixed field names.
    pub measures: Vec<String>,
}

impl ConfigurationLayout {
    /// Builds a layout from dimensions and measure names.
    pub fn new(dim_q: u32, dim_sigma: u32, measures: &[&str]) -> Self {
        Self {
            dim_q,
            dim_sigma,
            measures: measures.iter().map(|m| (*m).to_owned()).collect(),
        }
    }

    /// Checks the measure names; returns why they are unusable.
    pub(crate) fn validate(&self) -> Result<(), String> {
        for (i, name) in self.measures.iter().enumerate() {
            if !is_identifier(name) {
                return Err(format!(
                    "measure name {name:?} is not a protobuf identifier ([A-Za-z_][A-Za-z0-9_]*)"
                ));
            }
            if FIXED_FIELDS.contains(&name.as_str()) {
                return Err(format!("measure name {name:?} collides with a fixed field"));
            }
            if self.measures[..i].contains(name) {
                return Err(format!("measure name {name:?} appears twice"));
            }
        }
        // Field numbers 19000..=19999 are reserved by protobuf; stay far below.
        if self.measures.len() > 10_000 {
            return Err("more than 10000 measures".to_owned());
        }
        Ok(())
    }

    /// The serialized `google.protobuf.FileDescriptorSet` describing `wsmap.ConfigurationBatch`
    /// for this layout (the MCAP schema data).
    pub fn file_descriptor_set(&self) -> Vec<u8> {
        self.descriptor_set().encode_to_vec()
    }

    /// The descriptor set as a prost-types value.
    pub fn descriptor_set(&self) -> FileDescriptorSet {
        let mut fields = vec![
            field("index", FIELD_INDEX, Type::Uint64, true),
            field("dim_q", FIELD_DIM_Q, Type::Uint32, false),
            field("q", FIELD_Q, Type::Double, true),
            field("dim_sigma", FIELD_DIM_SIGMA, Type::Uint32, false),
            field("sigma", FIELD_SIGMA, Type::Double, true),
            field("flags", FIELD_FLAGS, Type::Uint32, true),
            field("case", FIELD_CASE, Type::Uint32, true),
            field(
                "singularity_type",
                FIELD_SINGULARITY_TYPE,
                Type::Uint32,
                true,
            ),
        ];
        fields.extend(
            self.measures
                .iter()
                .zip(FIRST_MEASURE_FIELD..)
                .map(|(name, number)| field(name, number, Type::Double, true)),
        );
        let message = DescriptorProto {
            name: Some("ConfigurationBatch".to_owned()),
            field: fields,
            ..Default::default()
        };
        FileDescriptorSet {
            file: vec![FileDescriptorProto {
                name: Some(PROTO_FILE.to_owned()),
                package: Some("wsmap".to_owned()),
                message_type: vec![message],
                // proto3: repeated scalars are packed by default, which is what we emit.
                syntax: Some("proto3".to_owned()),
                ..Default::default()
            }],
        }
    }

    /// Human-readable `.proto` text equivalent to [`Self::descriptor_set`] (for docs and the
    /// channel metadata).
    pub fn proto_source(&self) -> String {
        let mut s = String::from(
            "syntax = \"proto3\";\npackage wsmap;\n\nmessage ConfigurationBatch {\n  \
             repeated uint64 index = 1;\n  uint32 dim_q = 2;\n  repeated double q = 3;\n  \
             uint32 dim_sigma = 4;\n  repeated double sigma = 5;\n  \
             repeated uint32 flags = 6;\n  repeated uint32 case = 7;\n  \
             repeated uint32 singularity_type = 8;\n",
        );
        for (name, number) in self.measures.iter().zip(FIRST_MEASURE_FIELD..) {
            s.push_str(&format!("  repeated double {name} = {number};\n"));
        }
        s.push_str("}\n");
        s
    }
}

fn field(name: &str, number: u32, ty: Type, repeated: bool) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.to_owned()),
        number: Some(number as i32),
        label: Some(if repeated {
            Label::Repeated
        } else {
            Label::Optional
        } as i32),
        r#type: Some(ty as i32),
        // protoc always fills json_name; some readers expect it.
        json_name: Some(json_name(name)),
        ..Default::default()
    }
}

/// protoc's json_name rule: drop underscores, upper-case the letter after each.
fn json_name(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    let mut upper = false;
    for c in name.chars() {
        if c == '_' {
            upper = true;
        } else if upper {
            out.extend(c.to_uppercase());
            upper = false;
        } else {
            out.push(c);
        }
    }
    out
}

fn is_identifier(name: &str) -> bool {
    let mut chars = name.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// One batch of per-configuration records, column by column (borrowed from the engine).
///
/// `n = index.len()` configurations; `q` and `sigma` are row-major (`n × dim_q`,
/// `n × dim_sigma`); `measures[i]` is the column for the layout's `i`-th measure (length `n`).
/// `flags`, `case` and `singularity_type` have length `n`, or 0 when not recorded.
#[derive(Clone, Copy, Debug, Default)]
pub struct ConfigurationBatch<'a> {
    /// Global configuration indices.
    pub index: &'a [u64],
    /// Joint values, row-major `n × dim_q`.
    pub q: &'a [f64],
    /// Singular values, row-major `n × dim_sigma`.
    pub sigma: &'a [f64],
    /// One column per layout measure, in layout order.
    pub measures: &'a [&'a [f64]],
    /// Per-configuration flag bits (or empty).
    pub flags: &'a [u32],
    /// Per-configuration case number (or empty).
    pub case: &'a [u32],
    /// Per-configuration singularity type, 0 = none, 1 = I, 2 = II, 3 = III (or empty).
    pub singularity_type: &'a [u32],
}

impl ConfigurationBatch<'_> {
    /// Checks the slice lengths against the layout; returns why they don't match.
    pub(crate) fn validate(&self, layout: &ConfigurationLayout) -> Result<(), String> {
        let n = self.index.len();
        let check = |what: &str, len: usize, want: usize| {
            if len == want {
                Ok(())
            } else {
                Err(format!(
                    "{what} has {len} values, expected {want} for {n} configurations"
                ))
            }
        };
        check("q", self.q.len(), n * layout.dim_q as usize)?;
        check("sigma", self.sigma.len(), n * layout.dim_sigma as usize)?;
        if self.measures.len() != layout.measures.len() {
            return Err(format!(
                "{} measure columns given, the channel has {} ({:?})",
                self.measures.len(),
                layout.measures.len(),
                layout.measures
            ));
        }
        for (name, column) in layout.measures.iter().zip(self.measures) {
            check(name, column.len(), n)?;
        }
        for (what, len) in [
            ("flags", self.flags.len()),
            ("case", self.case.len()),
            ("singularity_type", self.singularity_type.len()),
        ] {
            if len != 0 && len != n {
                return Err(format!(
                    "{what} has {len} values, expected {n} (or 0 when not recorded)"
                ));
            }
        }
        Ok(())
    }

    /// Protobuf encoding of this batch (fields in field-number order, as protoc would).
    pub(crate) fn encode(&self, layout: &ConfigurationLayout) -> Vec<u8> {
        let measure_fields = || self.measures.iter().zip(FIRST_MEASURE_FIELD..);
        let len = wire::packed_varint_len(FIELD_INDEX, self.index)
            + wire::uint32_len(FIELD_DIM_Q, layout.dim_q)
            + wire::packed_f64_len(FIELD_Q, self.q)
            + wire::uint32_len(FIELD_DIM_SIGMA, layout.dim_sigma)
            + wire::packed_f64_len(FIELD_SIGMA, self.sigma)
            + wire::packed_varint_len(FIELD_FLAGS, self.flags)
            + wire::packed_varint_len(FIELD_CASE, self.case)
            + wire::packed_varint_len(FIELD_SINGULARITY_TYPE, self.singularity_type)
            + measure_fields()
                .map(|(c, f)| wire::packed_f64_len(f, c))
                .sum::<usize>();
        let mut buf = Vec::with_capacity(len);
        wire::put_packed_varint(&mut buf, FIELD_INDEX, self.index);
        wire::put_uint32(&mut buf, FIELD_DIM_Q, layout.dim_q);
        wire::put_packed_f64(&mut buf, FIELD_Q, self.q);
        wire::put_uint32(&mut buf, FIELD_DIM_SIGMA, layout.dim_sigma);
        wire::put_packed_f64(&mut buf, FIELD_SIGMA, self.sigma);
        wire::put_packed_varint(&mut buf, FIELD_FLAGS, self.flags);
        wire::put_packed_varint(&mut buf, FIELD_CASE, self.case);
        wire::put_packed_varint(&mut buf, FIELD_SINGULARITY_TYPE, self.singularity_type);
        for (column, number) in measure_fields() {
            wire::put_packed_f64(&mut buf, number, column);
        }
        debug_assert_eq!(buf.len(), len);
        buf
    }
}

/// A decoded batch of records (owned columns), for reading raw records back (`wsmap merge`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OwnedBatch {
    /// Global configuration indices.
    pub index: Vec<u64>,
    /// Joint values, row-major.
    pub q: Vec<f64>,
    /// Singular values, row-major.
    pub sigma: Vec<f64>,
    /// One column per layout measure.
    pub measures: Vec<Vec<f64>>,
    /// Flag bits (or empty).
    pub flags: Vec<u32>,
    /// Case numbers (or empty).
    pub case: Vec<u32>,
    /// Singularity types (or empty).
    pub singularity_type: Vec<u32>,
}

impl OwnedBatch {
    /// An empty batch with `measures` measure columns.
    pub fn new(measures: usize) -> Self {
        Self {
            measures: vec![Vec::new(); measures],
            ..Self::default()
        }
    }

    /// Configurations in the batch.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// No configurations.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Empties every column (keeping their memory).
    pub fn clear(&mut self) {
        self.index.clear();
        self.q.clear();
        self.sigma.clear();
        for m in &mut self.measures {
            m.clear();
        }
        self.flags.clear();
        self.case.clear();
        self.singularity_type.clear();
    }

    /// Borrowed view, for [`crate::MapWriter::write_configurations`].
    pub fn view<'a>(&'a self, measures: &'a mut Vec<&'a [f64]>) -> ConfigurationBatch<'a> {
        measures.clear();
        measures.extend(self.measures.iter().map(|m| &m[..]));
        ConfigurationBatch {
            index: &self.index,
            q: &self.q,
            sigma: &self.sigma,
            measures,
            flags: &self.flags,
            case: &self.case,
            singularity_type: &self.singularity_type,
        }
    }

    /// Appends rows `rows` of `other` (a batch of the same layout).
    pub fn extend_rows(
        &mut self,
        other: &OwnedBatch,
        rows: std::ops::Range<usize>,
        layout: &ConfigurationLayout,
    ) {
        let (dq, ds) = (layout.dim_q as usize, layout.dim_sigma as usize);
        self.index.extend_from_slice(&other.index[rows.clone()]);
        self.q
            .extend_from_slice(&other.q[rows.start * dq..rows.end * dq]);
        self.sigma
            .extend_from_slice(&other.sigma[rows.start * ds..rows.end * ds]);
        for (m, o) in self.measures.iter_mut().zip(&other.measures) {
            m.extend_from_slice(&o[rows.clone()]);
        }
        // Optional columns: present in both, or in neither.
        for (mine, theirs) in [
            (&mut self.flags, &other.flags),
            (&mut self.case, &other.case),
            (&mut self.singularity_type, &other.singularity_type),
        ] {
            if !theirs.is_empty() {
                mine.extend_from_slice(&theirs[rows.clone()]);
            }
        }
    }

    /// Decodes a message of a channel with `layout` into `self` (cleared first); says what
    /// is wrong with a damaged one.
    pub fn decode_into(&mut self, data: &[u8], layout: &ConfigurationLayout) -> Result<(), String> {
        self.clear();
        self.measures.resize(layout.measures.len(), Vec::new());
        let mut r = wire::Reader::new(data);
        let (mut dim_q, mut dim_sigma) = (0u32, 0u32);
        while let Some((field, wire_type)) = r.key()? {
            match (field, wire_type) {
                (FIELD_DIM_Q, wire::VARINT) => dim_q = r.varint()? as u32,
                (FIELD_DIM_SIGMA, wire::VARINT) => dim_sigma = r.varint()? as u32,
                (FIELD_INDEX, wire::LEN) => r.packed_varints(&mut self.index, |v| v)?,
                (FIELD_FLAGS, wire::LEN) => r.packed_varints(&mut self.flags, |v| v as u32)?,
                (FIELD_CASE, wire::LEN) => r.packed_varints(&mut self.case, |v| v as u32)?,
                (FIELD_SINGULARITY_TYPE, wire::LEN) => {
                    r.packed_varints(&mut self.singularity_type, |v| v as u32)?
                }
                (FIELD_Q, wire::LEN) => r.packed_f64s(&mut self.q)?,
                (FIELD_SIGMA, wire::LEN) => r.packed_f64s(&mut self.sigma)?,
                (f, wire::LEN)
                    if f >= FIRST_MEASURE_FIELD
                        && ((f - FIRST_MEASURE_FIELD) as usize) < layout.measures.len() =>
                {
                    r.packed_f64s(&mut self.measures[(f - FIRST_MEASURE_FIELD) as usize])?
                }
                (f, t) => return Err(format!("unexpected field {f} (wire type {t})")),
            }
        }
        if (dim_q, dim_sigma) != (layout.dim_q, layout.dim_sigma) {
            return Err(format!(
                "dimensions {dim_q}×{dim_sigma}, the channel says {}×{}",
                layout.dim_q, layout.dim_sigma
            ));
        }
        let mut measures = Vec::new();
        self.view(&mut measures).validate(layout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_decode_to_what_was_encoded() {
        let layout = ConfigurationLayout::new(2, 1, &["yoshikawa", "inv_condition"]);
        let (a, b) = ([0.5, f64::NAN], [1.0, -0.0]);
        let cols: [&[f64]; 2] = [&a, &b];
        let batch = ConfigurationBatch {
            index: &[7, u64::MAX],
            q: &[1.0, 2.0, 3.0, 4.0],
            sigma: &[0.25, f64::INFINITY],
            measures: &cols,
            flags: &[1, 0],
            case: &[],
            singularity_type: &[0, 3],
        };
        let bytes = batch.encode(&layout);
        let mut back = OwnedBatch::new(2);
        back.decode_into(&bytes, &layout).expect("decodes");
        let mut m = Vec::new();
        assert_eq!(back.view(&mut m).encode(&layout), bytes);
        assert_eq!(back.index, [7, u64::MAX]);
        assert!(back.case.is_empty());
        for cut in 0..bytes.len() {
            let _ = back.decode_into(&bytes[..cut], &layout);
        }
        assert!(back
            .decode_into(&bytes[..bytes.len() - 1], &layout)
            .is_err());
    }

    #[test]
    fn json_names_follow_protoc() {
        assert_eq!(json_name("singularity_type"), "singularityType");
        assert_eq!(json_name("inv_condition"), "invCondition");
        assert_eq!(json_name("q"), "q");
    }

    #[test]
    fn bad_measure_names_are_rejected() {
        for bad in ["", "1x", "a-b", "q", "case", "x y"] {
            assert!(
                ConfigurationLayout::new(2, 2, &[bad]).validate().is_err(),
                "{bad:?}"
            );
        }
        assert!(ConfigurationLayout::new(2, 2, &["a", "a"])
            .validate()
            .is_err());
        assert!(ConfigurationLayout::new(2, 2, &["yoshikawa", "_x9"])
            .validate()
            .is_ok());
    }
}
