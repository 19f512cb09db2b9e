//! Write every channel kind, read it back with the mcap crate, decode with prost.

use crate::common;

use std::collections::BTreeMap;

use common::*;
use foxglove::messages::{Grid, PointCloud, SceneUpdate};
use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::FileDescriptorSet;
use wsmap_mcap::*;

/// Mirrors the schema `write_sample` produces (measures at 16, 17, 18).
#[derive(Clone, PartialEq, prost::Message)]
struct Batch {
    #[prost(uint64, repeated, tag = "1")]
    index: Vec<u64>,
    #[prost(uint32, tag = "2")]
    dim_q: u32,
    #[prost(double, repeated, tag = "3")]
    q: Vec<f64>,
    #[prost(uint32, tag = "4")]
    dim_sigma: u32,
    #[prost(double, repeated, tag = "5")]
    sigma: Vec<f64>,
    #[prost(uint32, repeated, tag = "6")]
    flags: Vec<u32>,
    #[prost(uint32, repeated, tag = "7")]
    case: Vec<u32>,
    #[prost(uint32, repeated, tag = "8")]
    singularity_type: Vec<u32>,
    #[prost(double, repeated, tag = "16")]
    yoshikawa: Vec<f64>,
    #[prost(double, repeated, tag = "17")]
    inv_condition: Vec<f64>,
    #[prost(double, repeated, tag = "18")]
    sigma_min: Vec<f64>,
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn messages(buf: &[u8], topic: &str) -> Vec<mcap::Message<'static>> {
    mcap::MessageStream::new(buf)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == topic)
        .collect()
}

/// Unpacks one PointCloud/Grid field into f64s by its offset and type.
fn unpack(data: &[u8], stride: usize, offset: usize, ty: i32) -> Vec<f64> {
    use foxglove::messages::packed_element_field::NumericType;
    data.chunks_exact(stride)
        .map(|e| {
            let b = &e[offset..];
            match NumericType::try_from(ty).unwrap() {
                NumericType::Float32 => f32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
                NumericType::Float64 => f64::from_le_bytes(b[..8].try_into().unwrap()),
                NumericType::Uint32 => u32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
                NumericType::Uint8 => b[0] as f64,
                other => panic!("unexpected type {other:?}"),
            }
        })
        .collect()
}

fn field<'a>(
    fields: &'a [foxglove::messages::PackedElementField],
    name: &str,
) -> &'a foxglove::messages::PackedElementField {
    fields.iter().find(|f| f.name == name).unwrap()
}

#[test]
fn configurations_round_trip_exactly() {
    let dir = test_dir("configurations_round_trip_exactly");
    let path = write_sample(&dir.join("run.mcap"), options(Compression::Zstd), true);
    let buf = std::fs::read(&path).unwrap();

    let msgs = messages(&buf, TOPIC_CONFIGURATIONS);
    let expected = batches();
    assert_eq!(msgs.len(), expected.len(), "one message per batch");
    for (i, (m, want)) in msgs.iter().zip(&expected).enumerate() {
        assert_eq!(m.channel.message_encoding, "protobuf");
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.name, CONFIGURATION_BATCH_SCHEMA);
        assert_eq!(schema.encoding, "protobuf");
        assert_eq!(m.sequence, i as u32);
        let b = Batch::decode(&*m.data).unwrap();
        assert_eq!(b.index, want.index);
        assert_eq!(b.dim_q as usize, DIM_Q);
        assert_eq!(b.dim_sigma as usize, DIM_SIGMA);
        assert_eq!(
            bits(&b.q),
            bits(&want.q),
            "q bit-exact (-0.0, subnormal, max)"
        );
        assert_eq!(bits(&b.sigma), bits(&want.sigma));
        assert_eq!(bits(&b.yoshikawa), bits(&want.measures[0]));
        assert_eq!(bits(&b.inv_condition), bits(&want.measures[1]));
        assert_eq!(bits(&b.sigma_min), bits(&want.measures[2]));
        assert_eq!(b.flags, want.flags);
        assert_eq!(b.case, want.case);
        assert_eq!(b.singularity_type, want.singularity_type);
    }
    // Channel metadata repeats the layout.
    let ch = &msgs[0].channel;
    assert_eq!(ch.metadata["measures"], "yoshikawa,inv_condition,sigma_min");
    assert_eq!(ch.metadata["dim_q"], "3");
}

#[test]
fn configuration_schema_is_a_file_descriptor_set() {
    let layout = ConfigurationLayout::new(6, 6, &MEASURES);
    let fds = FileDescriptorSet::decode(&*layout.file_descriptor_set()).unwrap();
    assert_eq!(fds.file.len(), 1);
    let file = &fds.file[0];
    assert_eq!(file.package(), "wsmap");
    assert_eq!(file.syntax(), "proto3");
    assert!(file.dependency.is_empty(), "self-contained");
    let msg = &file.message_type[0];
    assert_eq!(
        format!("{}.{}", file.package(), msg.name()),
        CONFIGURATION_BATCH_SCHEMA
    );
    let got: Vec<(&str, i32, Type, Label)> = msg
        .field
        .iter()
        .map(|f| (f.name(), f.number(), f.r#type(), f.label()))
        .collect();
    use Label::{Optional as O, Repeated as R};
    assert_eq!(
        got,
        [
            ("index", 1, Type::Uint64, R),
            ("dim_q", 2, Type::Uint32, O),
            ("q", 3, Type::Double, R),
            ("dim_sigma", 4, Type::Uint32, O),
            ("sigma", 5, Type::Double, R),
            ("flags", 6, Type::Uint32, R),
            ("case", 7, Type::Uint32, R),
            ("singularity_type", 8, Type::Uint32, R),
            ("yoshikawa", 16, Type::Double, R),
            ("inv_condition", 17, Type::Double, R),
            ("sigma_min", 18, Type::Double, R),
        ]
    );
    // Same measure list, same bytes: the schema is deterministic.
    assert_eq!(
        layout.file_descriptor_set(),
        ConfigurationLayout::new(6, 6, &MEASURES).file_descriptor_set()
    );
    assert!(layout
        .proto_source()
        .contains("repeated double sigma_min = 18;"));

    // The schema stored in the file is exactly this descriptor set.
    let dir = test_dir("configuration_schema_is_a_file_descriptor_set");
    let path = write_sample(&dir.join("run.mcap"), options(Compression::None), true);
    let buf = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    let schema = summary
        .schemas
        .values()
        .find(|s| s.name == CONFIGURATION_BATCH_SCHEMA)
        .unwrap();
    assert_eq!(
        &*schema.data,
        &ConfigurationLayout::new(DIM_Q as u32, DIM_SIGMA as u32, &MEASURES).file_descriptor_set()
            [..]
    );
}

#[test]
fn point_clouds_decode_to_the_same_values() {
    let dir = test_dir("point_clouds_decode_to_the_same_values");
    let path = write_sample(&dir.join("run.mcap"), options(Compression::Lz4), true);
    let buf = std::fs::read(path).unwrap();

    let msgs = messages(&buf, TOPIC_VOXELS);
    assert_eq!(msgs.len(), 1);
    let schema = msgs[0].channel.schema.as_ref().unwrap();
    assert_eq!(schema.name, "foxglove.PointCloud");
    assert_eq!(schema.encoding, "protobuf");
    let fds = FileDescriptorSet::decode(&*schema.data).unwrap();
    assert!(fds
        .file
        .iter()
        .any(|f| f.message_type.iter().any(|m| m.name() == "PointCloud")));

    let pc = PointCloud::decode(&*msgs[0].data).unwrap();
    assert_eq!(pc.frame_id, "world");
    let names: Vec<&str> = pc.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(
        names,
        ["x", "y", "z", "yoshikawa", "best_yoshikawa", "count"]
    );
    let offsets: Vec<u32> = pc.fields.iter().map(|f| f.offset).collect();
    assert_eq!(offsets, [0, 4, 8, 12, 16, 24], "f64 aligned to 8");
    assert_eq!(pc.point_stride, 32);
    let v = voxels();
    assert_eq!(pc.data.len(), v.positions.len() * 32);
    let stride = pc.point_stride as usize;
    let get = |name: &str| {
        let f = field(&pc.fields, name);
        unpack(&pc.data, stride, f.offset as usize, f.r#type)
    };
    for (axis, name) in ["x", "y", "z"].iter().enumerate() {
        let want: Vec<f64> = v.positions.iter().map(|p| p[axis] as f64).collect();
        assert_eq!(get(name), want, "{name}");
    }
    let want: Vec<f64> = v.yoshikawa.iter().map(|&x| x as f64).collect();
    assert_eq!(get("yoshikawa"), want);
    assert_eq!(bits(&get("best_yoshikawa")), bits(&v.best_yoshikawa));
    let want: Vec<f64> = v.count.iter().map(|&x| x as f64).collect();
    assert_eq!(get("count"), want);

    // Singularities: `type` field, UINT8, values 1..=3.
    let msgs = messages(&buf, TOPIC_SINGULARITIES);
    let pc = PointCloud::decode(&*msgs[0].data).unwrap();
    let t = field(&pc.fields, "type");
    assert_eq!(
        t.r#type,
        foxglove::messages::packed_element_field::NumericType::Uint8 as i32
    );
    let stride = pc.point_stride as usize;
    assert_eq!(
        unpack(&pc.data, stride, t.offset as usize, t.r#type),
        [1.0, 2.0, 3.0]
    );
    let s = field(&pc.fields, "sigma_min");
    assert_eq!(
        unpack(&pc.data, stride, s.offset as usize, s.r#type),
        [0.0, 1e-9f32 as f64, 2e-9f32 as f64]
    );
}

#[test]
fn grid_and_ellipsoids_decode() {
    let dir = test_dir("grid_and_ellipsoids_decode");
    let path = write_sample(&dir.join("run.mcap"), options(Compression::Zstd), true);
    let buf = std::fs::read(path).unwrap();

    let msgs = messages(&buf, TOPIC_SLICE);
    assert_eq!(
        msgs[0].channel.schema.as_ref().unwrap().name,
        "foxglove.Grid"
    );
    let g = Grid::decode(&*msgs[0].data).unwrap();
    assert_eq!(g.column_count, 4);
    assert_eq!(g.cell_stride, 16); // f32 at 0, f64 at 8
    assert_eq!(g.row_stride, 64);
    assert_eq!(g.data.len(), 3 * 64);
    let cs = g.cell_size.unwrap();
    assert_eq!((cs.x, cs.y), (0.1, 0.2));
    let p = g.pose.unwrap().position.unwrap();
    assert_eq!((p.x, p.y, p.z), (-1.0, -2.0, 0.5));
    let f = field(&g.fields, "fraction_singular");
    let frac = unpack(&g.data, 16, f.offset as usize, f.r#type);
    let want: Vec<f64> = (0..12).map(|i| i as f64 / 12.0).collect();
    assert_eq!(bits(&frac), bits(&want));

    let msgs = messages(&buf, TOPIC_ELLIPSOIDS);
    assert_eq!(
        msgs[0].channel.schema.as_ref().unwrap().name,
        "foxglove.SceneUpdate"
    );
    let u = SceneUpdate::decode(&*msgs[0].data).unwrap();
    assert_eq!(u.entities.len(), 1);
    let e = &u.entities[0];
    assert_eq!(e.id, "ellipsoids");
    assert_eq!(e.spheres.len(), 2);
    let s0 = e.spheres[0];
    let size = s0.size.unwrap();
    assert_eq!((size.x, size.y, size.z), (0.6, 0.4, 0.2), "diameters = 2 σ");
    let q = s0.pose.unwrap().orientation.unwrap();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!((q.z - h).abs() < 1e-12 && (q.w - h).abs() < 1e-12 && q.x == 0.0 && q.y == 0.0);
    let pos = s0.pose.unwrap().position.unwrap();
    assert_eq!((pos.x, pos.y, pos.z), (0.5, 0.0, 1.0));
    let c = e.spheres[1].color.unwrap();
    assert_eq!((c.r, c.g, c.b, c.a), (1.0, 0.0, 0.0, 1.0));
}

#[test]
fn summary_statistics_and_metadata() {
    let dir = test_dir("summary_statistics_and_metadata");
    let path = write_sample(&dir.join("run.mcap"), options(Compression::Zstd), true);
    let s = inspect(&path).unwrap();

    let want: Vec<(String, String, u64)> = [
        (TOPIC_CONFIGURATIONS, CONFIGURATION_BATCH_SCHEMA, 3),
        (TOPIC_VOXELS, "foxglove.PointCloud", 1),
        (TOPIC_SINGULARITIES, "foxglove.PointCloud", 1),
        (TOPIC_SLICE, "foxglove.Grid", 1),
        (TOPIC_ELLIPSOIDS, "foxglove.SceneUpdate", 1),
    ]
    .into_iter()
    .map(|(t, s, n)| (t.to_owned(), s.to_owned(), n))
    .collect();
    assert_eq!(s.channels, want);
    assert_eq!(s.channel(TOPIC_VOXELS), Some(("foxglove.PointCloud", 1)));

    let st = &s.statistics;
    assert_eq!(st.message_count, 7);
    assert_eq!(st.channel_count, 5);
    assert_eq!(st.schema_count, 4, "the two point clouds share a schema");
    assert_eq!(st.metadata_count, 2);
    assert!(st.chunk_count >= 2, "4 KiB chunks: {st:?}");
    // Deterministic times: message n at n ns.
    assert_eq!((st.message_start_time, st.message_end_time), (0, 6));
    assert_eq!(s.compressions, ["zstd"]);

    assert_eq!(s.complete(), Some(true));
    let run = s.metadata(METADATA_RUN).unwrap();
    let info = run_info();
    assert_eq!(run["job"], info.job);
    assert_eq!(run["wsmap_version"], "9.9.9");
    assert_eq!(run["svd_backend"], "faer");
    assert_eq!(run["host"], "testhost");
    assert_eq!(run["start_time"], "2023-11-14T22:13:20.123456789Z");
    assert_eq!(run["start_time_unix_ns"], "1700000000123456789");
    assert_eq!(run["format"], FORMAT);
    assert_eq!(run["log_time"], LOG_TIME_CONVENTION);
    assert_eq!(run["seed"], "42");
    assert_eq!(
        s.metadata(METADATA_SUMMARY).unwrap(),
        &summary_map(),
        "summary record round-trips"
    );

    // The mcap summary section has chunk indexes with message indexes for every channel.
    let buf = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    assert_eq!(summary.chunk_indexes.len() as u32, st.chunk_count);
    let indexed: std::collections::BTreeSet<u16> = summary
        .chunk_indexes
        .iter()
        .flat_map(|c| c.message_index_offsets.keys().copied())
        .collect();
    assert_eq!(indexed.len(), 5);
    let mut seen = 0;
    // Schema and channel records go into chunks too: with a chunk size smaller than the
    // Foxglove descriptors, the first chunk holds no messages and has no message index.
    for chunk in summary
        .chunk_indexes
        .iter()
        .filter(|c| !c.message_index_offsets.is_empty())
    {
        let idx = summary.read_message_indexes(&buf, chunk).unwrap();
        seen += idx.values().map(Vec::len).sum::<usize>();
    }
    assert_eq!(seen, 7);
}

#[test]
fn every_compression_reads_back() {
    for (c, name) in [
        (Compression::Zstd, "zstd"),
        (Compression::Lz4, "lz4"),
        (Compression::None, ""),
    ] {
        let dir = test_dir(&format!("every_compression_reads_back_{name}"));
        let path = write_sample(&dir.join("run.mcap"), options(c), true);
        let s = inspect(&path).unwrap();
        assert_eq!(s.compressions, [name], "{c:?}");
        let buf = std::fs::read(&path).unwrap();
        let msgs = messages(&buf, TOPIC_CONFIGURATIONS);
        let b = Batch::decode(&*msgs[2].data).unwrap();
        assert_eq!(b.index, batches()[2].index, "{c:?}");
    }
}

#[test]
fn output_is_deterministic() {
    let dir = test_dir("output_is_deterministic");
    let write = |name: &str, threads: u32| {
        let opts = WriterOptions {
            compression_threads: threads,
            ..options(Compression::Zstd)
        };
        std::fs::read(write_sample(&dir.join(name), opts, true)).unwrap()
    };
    let a = write("a.mcap", 1);
    assert_eq!(a, write("b.mcap", 1), "same job, same bytes");
    assert_eq!(
        a,
        write("c.mcap", 2),
        "zstd output independent of worker count"
    );
    assert_eq!(a, write("d.mcap", 4));

    // Only the run metadata differs when the start time and host do.
    let opts = WriterOptions {
        run: RunInfo {
            host: "other".to_owned(),
            start_time: Some(std::time::SystemTime::now()),
            ..run_info()
        },
        ..options(Compression::Zstd)
    };
    let other = std::fs::read(write_sample(&dir.join("e.mcap"), opts, true)).unwrap();
    let strip = |b: &[u8]| -> Vec<Vec<u8>> {
        mcap::MessageStream::new(b)
            .unwrap()
            .map(|m| m.unwrap().data.into_owned())
            .collect()
    };
    assert_eq!(strip(&a), strip(&other));
}

#[test]
fn layout_and_data_errors_are_reported() {
    let dir = test_dir("layout_and_data_errors_are_reported");
    let mut w = MapWriter::create(dir.join("x.mcap"), WriterOptions::default()).unwrap();
    let err = w
        .add_configuration_channel("/bad", ConfigurationLayout::new(1, 1, &["q"]))
        .unwrap_err();
    assert!(matches!(err, Error::Channel { .. }), "{err}");

    let ch = w
        .add_configuration_channel(TOPIC_CONFIGURATIONS, ConfigurationLayout::new(2, 1, &["m"]))
        .unwrap();
    let dup = w.add_point_cloud_channel(TOPIC_CONFIGURATIONS).unwrap_err();
    assert!(dup.to_string().contains("already added"), "{dup}");

    let bad = ConfigurationBatch {
        index: &[1, 2],
        q: &[0.0; 3], // needs 4
        sigma: &[0.0; 2],
        measures: &[&[0.0, 0.0]],
        ..Default::default()
    };
    let err = w.write_configurations(ch, &bad).unwrap_err();
    assert!(
        matches!(&err, Error::InvalidData { reason, .. } if reason.contains("q has 3 values")),
        "{err}"
    );
    let no_measure = ConfigurationBatch {
        q: &[0.0; 4],
        measures: &[],
        ..bad
    };
    assert!(w.write_configurations(ch, &no_measure).is_err());
    let bad_flags = ConfigurationBatch {
        q: &[0.0; 4],
        flags: &[1],
        ..bad
    };
    assert!(w.write_configurations(ch, &bad_flags).is_err());

    let pc = w.add_point_cloud_channel(TOPIC_VOXELS).unwrap();
    let err = w
        .write_point_cloud(
            pc,
            &PointCloudData {
                positions: &[[0.0; 3]; 2],
                fields: &[ScalarField::f32("yoshikawa", &[1.0])],
            },
        )
        .unwrap_err();
    assert!(err.to_string().contains("yoshikawa"), "{err}");
    let err = w
        .write_point_cloud(
            pc,
            &PointCloudData {
                positions: &[[0.0; 3]],
                fields: &[ScalarField::f32("x", &[1.0])],
            },
        )
        .unwrap_err();
    assert!(err.to_string().contains("reserved"), "{err}");

    // A handle from another writer is refused.
    let dir2 = test_dir("layout_and_data_errors_are_reported_2");
    let mut other = MapWriter::create(dir2.join("y.mcap"), WriterOptions::default()).unwrap();
    let foreign = other.add_point_cloud_channel(TOPIC_VOXELS).unwrap();
    let _ = w.add_grid_channel(TOPIC_SLICE).unwrap();
    assert!(w
        .write_point_cloud(
            foreign,
            &PointCloudData {
                positions: &[],
                fields: &[]
            }
        )
        .is_err());

    // Validation errors write nothing and leave the writer usable.
    let ok = ConfigurationBatch {
        index: &[1, 2],
        q: &[0.0; 4],
        sigma: &[0.0; 2],
        measures: &[&[0.5, 0.25]],
        ..Default::default()
    };
    w.write_configurations(ch, &ok).unwrap();
    let path = w.finish(true).unwrap();
    let s = inspect(path).unwrap();
    assert_eq!(
        s.channel(TOPIC_CONFIGURATIONS),
        Some((CONFIGURATION_BATCH_SCHEMA, 1))
    );
    assert_eq!(s.metadata(METADATA_SUMMARY), None);
    drop(other);
}

#[test]
fn empty_file_is_valid() {
    let dir = test_dir("empty_file_is_valid");
    let w = MapWriter::create(dir.join("empty.mcap"), WriterOptions::default()).unwrap();
    let path = w.finish(true).unwrap();
    let s = inspect(path).unwrap();
    assert!(s.channels.is_empty());
    assert_eq!(s.statistics.message_count, 0);
    assert_eq!(s.complete(), Some(true));
    let run: &BTreeMap<String, String> = s.metadata(METADATA_RUN).unwrap();
    assert_eq!(run["wsmap_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(run["start_time"], "");
}
