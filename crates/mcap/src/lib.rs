//! MCAP output for wsmap: columnar per-configuration batches and Foxglove map messages.
//!
//! [`MapWriter`] writes one chunked MCAP file (zstd by default, or lz4, or uncompressed) with
//! a full summary section (statistics, chunk and message indexes, metadata indexes), under a
//! temporary name that a successful [`MapWriter::finish`] renames into place.
//!
//! # Channels
//!
//! | default topic | schema | content |
//! |---|---|---|
//! | [`TOPIC_CONFIGURATIONS`] | `wsmap.ConfigurationBatch` | one message per batch of configurations |
//! | [`TOPIC_VOXELS`] | `foxglove.PointCloud` | voxel map: x, y, z + named scalar fields |
//! | [`TOPIC_SLICE`] | `foxglove.Grid` | 2-D slices of the map |
//! | [`TOPIC_SINGULARITIES`] | `foxglove.PointCloud` | singular tool points with a `type` field |
//! | [`TOPIC_NEAR_SINGULARITIES`] | `foxglove.PointCloud` | near-singular (ill-conditioned) tool points |
//! | [`TOPIC_ELLIPSOIDS`] | `foxglove.SceneUpdate` | ellipsoids as sphere primitives |
//!
//! All schemas use encoding `protobuf` with a serialized `google.protobuf.FileDescriptorSet`
//! as schema data, so any protobuf reader can decode every channel from the file alone. The
//! per-configuration schema is built at runtime from a [`ConfigurationLayout`]:
//!
//! ```proto
//! syntax = "proto3";
//! package wsmap;
//! message ConfigurationBatch {
//!   repeated uint64 index = 1;            // packed
//!   uint32 dim_q = 2;
//!   repeated double q = 3;                // row-major n × dim_q
//!   uint32 dim_sigma = 4;
//!   repeated double sigma = 5;            // row-major n × dim_sigma
//!   repeated uint32 flags = 6;            // n values, or absent
//!   repeated uint32 case = 7;             // n values, or absent
//!   repeated uint32 singularity_type = 8; // n values, or absent
//!   // 9..=15 reserved
//!   repeated double <measure 0> = 16;     // e.g. yoshikawa
//!   repeated double <measure 1> = 17;     // e.g. inv_condition, ...
//! }
//! ```
//!
//! # Metadata
//!
//! [`METADATA_RUN`] (`wsmap`): `format`, `job` (job file text), `wsmap_version`,
//! `svd_backend`, `host`, `start_time` (RFC 3339 UTC), `start_time_unix_ns`, `log_time` (the
//! convention below), `complete` (`"true"`/`"false"`), plus [`RunInfo::extra`].
//! [`METADATA_SUMMARY`] (`wsmap_summary`): the engine's key/value summary.
//!
//! # Determinism
//!
//! Message times are not wall-clock: the `n`-th message of the file (0-based) has
//! `log_time = publish_time = n` ns, and Foxglove messages carry the same `timestamp`. Schema
//! field numbers follow the measure order and packing is fixed, so the same job produces
//! byte-identical files except for the `wsmap` metadata (start time, host). Keep
//! [`WriterOptions::compression_threads`] ≥ 1 (the default) for identical zstd output on
//! machines with different core counts.
//!
//! # Example
//!
//! ```no_run
//! use wsmap_mcap::*;
//! # fn main() -> Result<(), Error> {
//! let mut w = MapWriter::create("out.mcap", WriterOptions::default())?;
//! let layout = ConfigurationLayout::new(2, 2, &["yoshikawa"]);
//! let ch = w.add_configuration_channel(TOPIC_CONFIGURATIONS, layout)?;
//! w.write_configurations(ch, &ConfigurationBatch {
//!     index: &[0, 1],
//!     q: &[0.0, 0.1, 0.2, 0.3],
//!     sigma: &[1.0, 0.5, 0.9, 0.4],
//!     measures: &[&[0.5, 0.36]],
//!     ..Default::default()
//! })?;
//! w.finish(true)?; // out.mcap.tmp -> out.mcap
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

mod atomic;
mod check;
mod configurations;
mod error;
mod inspect;
mod maps;
mod pieces;
mod splice;
pub mod stream;
mod wire;
mod writeback;
mod writer;

pub use atomic::{AtomicOutput, TEMP_SUFFIX};
pub use configurations::{
    ConfigurationBatch, ConfigurationLayout, OwnedBatch, CONFIGURATION_BATCH_SCHEMA, FIELD_CASE,
    FIELD_DIM_Q, FIELD_DIM_SIGMA, FIELD_FLAGS, FIELD_INDEX, FIELD_Q, FIELD_SIGMA,
    FIELD_SINGULARITY_TYPE, FIRST_MEASURE_FIELD,
};
pub use error::{Error, Result};
pub use inspect::{inspect, inspect_bytes, Statistics, Summary};
pub use maps::{
    rotate_vector, rotation_to_quaternion, Ellipsoid, FieldValues, GridData, PointCloudData,
    ScalarField,
};
pub use writer::{
    format_rfc3339, host_name, BinaryChannel, Compression, ConfigurationChannel, GridChannel,
    JsonChannel, MapWriter, PointCloudChannel, RunInfo, SceneChannel, WriterOptions, FORMAT,
    KEY_COMPLETE, LOG_TIME_CONVENTION, METADATA_RUN, METADATA_SUMMARY, TOPIC_CONFIGURATIONS,
    TOPIC_ELLIPSOIDS, TOPIC_NEAR_SINGULARITIES, TOPIC_SINGULARITIES, TOPIC_SLICE, TOPIC_VOXELS,
};
