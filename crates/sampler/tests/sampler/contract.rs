//! The index → configuration contract: fill_chunk == fill, shards and chunks reproduce the full
//! run, seeds are deterministic.

use crate::common;

use common::{all_kinds, all_rows, bits};
use wsmap_sampler::{chunks, shard, Axis, Halton, Sampler, Sobol, UniformRandom};
use wsmap_test_support::Rng;

#[test]
fn samplers_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<Sampler>();
}

#[test]
fn fill_chunk_equals_fill_on_random_ranges() {
    let mut rng = Rng::new(0x1234_5678);
    for (name, s) in all_kinds() {
        let full = all_rows(&s);
        let dim = s.dim();
        let len = s.len();
        for _ in 0..200 {
            let start = rng.below(len);
            let count = rng.below(len - start + 1) as usize;
            let mut out = vec![f64::NAN; count * dim];
            s.fill_chunk(start, count, &mut out);
            let a = start as usize * dim;
            assert_eq!(
                bits(&out),
                bits(&full[a..a + count * dim]),
                "{name} {start}+{count}"
            );
        }
        // The whole set at once, and the last row alone.
        let mut out = vec![0.0; len as usize * dim];
        s.fill_chunk(0, len as usize, &mut out);
        assert_eq!(bits(&out), bits(&full), "{name}");
        s.fill_chunk(len - 1, 1, &mut out[..dim]);
        assert_eq!(bits(&out[..dim]), bits(&full[full.len() - dim..]), "{name}");
    }
}

#[test]
fn sobol_chunks_far_into_the_sequence_equal_fill() {
    // The Gray-code recursion crosses high bit positions here.
    let s = Sampler::Sobol(Sobol::new(common::unit_axes(21), 1 << 32, Some(3)).unwrap());
    for start in [(1u64 << 31) - 5, (1 << 32) - 9, 123_456_789] {
        let mut chunk = vec![0.0; 9 * 21];
        s.fill_chunk(start, 9, &mut chunk);
        for r in 0..9 {
            let mut row = [0.0; 21];
            s.fill(start + r as u64, &mut row);
            assert_eq!(
                bits(&row),
                bits(&chunk[r * 21..(r + 1) * 21]),
                "{start}+{r}"
            );
        }
    }
}

#[test]
fn shards_are_balanced_disjoint_and_cover_exactly() {
    for len in [0u64, 1, 2, 7, 100, 1001, u64::MAX] {
        for n in 1..=12u64 {
            let mut next = 0;
            let (mut min, mut max) = (u64::MAX, 0);
            for k in 0..n {
                let r = shard(len, k, n);
                assert_eq!(r.start, next, "len {len} shard {k}/{n} not contiguous");
                assert!(r.end >= r.start);
                min = min.min(r.end - r.start);
                max = max.max(r.end - r.start);
                next = r.end;
            }
            assert_eq!(next, len, "len {len}, n {n}: shards do not cover");
            assert!(max - min <= 1, "len {len}, n {n}: unbalanced {min}..{max}");
        }
    }
}

#[test]
fn chunks_split_a_range_exactly() {
    let c: Vec<_> = chunks(10..33, 10).collect();
    assert_eq!(c, vec![10..20, 20..30, 30..33]);
    assert_eq!(chunks(5..5, 3).count(), 0);
    assert_eq!(chunks(0..9, 3).size_hint(), (3, Some(3)));
    let c: Vec<_> = chunks(u64::MAX - 5..u64::MAX, 4).collect();
    assert_eq!(c, vec![u64::MAX - 5..u64::MAX - 1, u64::MAX - 1..u64::MAX]);
}

#[test]
fn sharded_chunked_runs_reproduce_the_full_run() {
    for (name, s) in all_kinds() {
        let dim = s.dim();
        let full = all_rows(&s);
        for n in [1u64, 2, 3, 8] {
            for chunk in [1usize, 7, 64, 5000] {
                let mut got = Vec::with_capacity(full.len());
                // Shards evaluated in reverse order, as independent processes might finish.
                let mut parts: Vec<Vec<f64>> = (0..n)
                    .rev()
                    .map(|k| {
                        let mut part = Vec::new();
                        for r in chunks(shard(s.len(), k, n), chunk) {
                            let mut buf = vec![0.0; (r.end - r.start) as usize * dim];
                            s.fill_chunk(r.start, buf.len() / dim, &mut buf);
                            part.extend(buf);
                        }
                        part
                    })
                    .collect();
                parts.reverse();
                parts.into_iter().for_each(|p| got.extend(p));
                assert_eq!(bits(&got), bits(&full), "{name}: {n} shards, chunk {chunk}");
            }
        }
    }
}

#[test]
fn threads_see_the_same_rows() {
    let kinds = all_kinds();
    let expected: Vec<Vec<f64>> = kinds.iter().map(|(_, s)| all_rows(s)).collect();
    std::thread::scope(|scope| {
        for t in 0..3 {
            let kinds = &kinds;
            let expected = &expected;
            scope.spawn(move || {
                for ((name, s), want) in kinds.iter().zip(expected) {
                    // Each thread walks the set from a different offset.
                    let len = s.len();
                    let dim = s.dim();
                    let mut row = vec![0.0; dim];
                    for step in 0..len {
                        let i = (step + t * len / 3) % len;
                        s.fill(i, &mut row);
                        let a = i as usize * dim;
                        assert_eq!(bits(&row), bits(&want[a..a + dim]), "{name} row {i}");
                    }
                }
            });
        }
    });
}

#[test]
fn same_seed_same_points_different_seed_different_points() {
    let axes = common::mixed_axes();
    type Make = fn(Vec<Axis>, u64) -> Sampler;
    let makers: [(&str, Make); 3] = [
        ("random", |a, seed| {
            Sampler::Random(UniformRandom::new(a, 256, seed).unwrap())
        }),
        ("sobol", |a, seed| {
            Sampler::Sobol(Sobol::new(a, 256, Some(seed)).unwrap())
        }),
        ("halton", |a, seed| {
            Sampler::Halton(Halton::new(a, 256, Some(seed)).unwrap())
        }),
    ];
    for (name, make) in makers {
        let a = all_rows(&make(axes.clone(), 5));
        let b = all_rows(&make(axes.clone(), 5));
        assert_eq!(bits(&a), bits(&b), "{name}: same seed");
        let c = all_rows(&make(axes.clone(), 6));
        // Compare the free columns only (column 2 is fixed).
        let differing = a
            .chunks(4)
            .zip(c.chunks(4))
            .filter(|(x, y)| x[0] != y[0] && x[1] != y[1] && x[3] != y[3])
            .count();
        assert!(
            differing > 250,
            "{name}: seeds 5 and 6 share {} of 256 rows",
            256 - differing
        );
        for row in a.chunks(4) {
            assert_eq!(row[2], 1.25, "{name}: fixed column");
        }
    }
}

#[test]
fn random_fixed_column_leaves_others_unchanged() {
    let free = common::unit_axes(3);
    let mut slice = free.clone();
    slice[1] = Axis::fixed("q2", 0.5);
    let a = all_rows(&Sampler::Random(UniformRandom::new(free, 100, 1).unwrap()));
    let b = all_rows(&Sampler::Random(UniformRandom::new(slice, 100, 1).unwrap()));
    for (x, y) in a.chunks(3).zip(b.chunks(3)) {
        assert_eq!((x[0], x[2]), (y[0], y[2]));
        assert_eq!(y[1], 0.5);
    }
}

#[test]
#[should_panic(expected = "out of range")]
fn fill_past_the_end_panics() {
    let s = Sampler::Random(UniformRandom::new(common::unit_axes(2), 10, 0).unwrap());
    s.fill(10, &mut [0.0; 2]);
}

#[test]
#[should_panic(expected = "output buffer")]
fn fill_chunk_wrong_buffer_panics() {
    let s = Sampler::Random(UniformRandom::new(common::unit_axes(2), 10, 0).unwrap());
    s.fill_chunk(0, 3, &mut [0.0; 5]);
}
