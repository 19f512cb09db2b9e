//! Every lane type against the one-lane reference (`f64` / `f32`), bit for bit, on random and
//! special values (signed zeros, subnormals, infinities, NaN).

use wsmap_simd::{Arch, Isa, Kernel, Lane, LaneF32, LANES};

/// Number of results per lane that [`AllOps`] writes.
const OUTPUTS: usize = 22;

/// Applies every operation of the traits to lanes `a`, `b`, `c` and stores one vector per result.
struct AllOps<'a> {
    a: &'a [f64],
    b: &'a [f64],
    c: &'a [f64],
    out: &'a mut [f64],
    lanes: &'a mut usize,
}

impl Kernel for AllOps<'_> {
    type Output = ();
    #[inline(always)]
    fn run<V: Lane>(self) {
        *self.lanes = V::LANES;
        for chunk in 0..LANES / V::LANES {
            let at = chunk * V::LANES;
            let (a, b, c) = (
                V::load(&self.a[at..]),
                V::load(&self.b[at..]),
                V::load(&self.c[at..]),
            );
            let one = V::splat(1.0);
            let m = a.gt(b);
            let e = a.eq(b);
            let (fa, fb) = (a.to_f32(), b.to_f32());
            let f = (fa * fa + fb * fb).sqrt() / (fa.abs() + <V::F32 as LaneF32>::splat(1.5))
                - fb.copysign(fa);
            let results = [
                a + b,
                a - b,
                a * b,
                a / b,
                a.mul_add(b, c),
                a.mul_sub(b, c),
                a.sqrt(),
                a.abs(),
                a.max(b),
                a.copysign(b),
                V::select(m, a, b),
                V::select(e, one, c),
                V::select(V::mask_or(m, e), a, c),
                V::select(V::mask_and(m, e), a, c),
                V::select(V::mask_andnot(m, e), a, c),
                V::select(V::mask_none(), a, c),
                V::splat(V::any(m) as u8 as f64),
                V::splat(a.lane0()),
                a.pow2_recip(),
                V::from_f32(fa),
                V::from_f32(f),
                V::from_f32(fa / fb),
            ];
            for (r, v) in results.into_iter().enumerate() {
                v.store(&mut self.out[r * LANES + at..]);
            }
        }
    }
}

fn run(arch: Arch, a: &[f64], b: &[f64], c: &[f64]) -> (Vec<f64>, usize) {
    let mut out = vec![0.0; OUTPUTS * LANES];
    let mut lanes = 0;
    arch.dispatch(AllOps {
        a,
        b,
        c,
        out: &mut out,
        lanes: &mut lanes,
    });
    (out, lanes)
}

/// The same operations on `f64`, one lane at a time (`any` and `lane0` see one lane there, so
/// those two rows are recomputed over the 8-lane vector).
fn reference(a: &[f64], b: &[f64], c: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; OUTPUTS * LANES];
    let mut lanes = 0;
    AllOps {
        a,
        b,
        c,
        out: &mut out,
        lanes: &mut lanes,
    }
    .run::<f64>();
    assert_eq!(lanes, 1);
    let any = (0..LANES).any(|l| a[l] > b[l]) as u8 as f64;
    for l in 0..LANES {
        out[16 * LANES + l] = any;
        out[17 * LANES + l] = a[0];
    }
    out
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn value(&mut self) -> f64 {
        const SPECIAL: [f64; 10] = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE / 8.0,
            1e300,
            -1e-300,
        ];
        let r = self.next();
        if r.is_multiple_of(5) {
            SPECIAL[(r >> 8) as usize % SPECIAL.len()]
        } else {
            let x = (r >> 11) as f64 / (1u64 << 53) as f64;
            (x - 0.5) * 10f64.powi(((r >> 3) % 9) as i32 - 4)
        }
    }
}

fn same_bits(x: f64, y: f64) -> bool {
    x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan())
}

#[test]
fn every_available_lane_type_matches_the_one_lane_reference_bit_for_bit() {
    let available = Isa::available();
    assert!(available.contains(&Isa::Portable));
    let mut rng = Rng(7);
    for round in 0..2000 {
        let mut v = || (0..LANES).map(|_| rng.value()).collect::<Vec<_>>();
        let (a, b, c) = (v(), v(), v());
        let want = reference(&a, &b, &c);
        for &isa in &available {
            let (got, lanes) = run(Arch::new(isa).unwrap(), &a, &b, &c);
            assert_eq!(lanes, LANES, "{isa}");
            for (i, (&g, &w)) in got.iter().zip(&want).enumerate() {
                assert!(
                    same_bits(g, w),
                    "{isa}, round {round}, result {} lane {}: {g:e} vs reference {w:e} \
                     (a {:e}, b {:e}, c {:e})",
                    i / LANES,
                    i % LANES,
                    a[i % LANES],
                    b[i % LANES],
                    c[i % LANES]
                );
            }
        }
    }
}

#[test]
fn arch_holds_only_paths_this_cpu_runs() {
    for isa in Isa::ALL {
        assert_eq!(Arch::new(isa).is_some(), isa.is_available(), "{isa}");
        assert_eq!(Isa::from_name(isa.name()), Some(isa));
    }
    assert!(Arch::detect().isa().is_available());
    assert_eq!(Arch::portable().isa(), Isa::Portable);
    assert_eq!(Isa::from_name("sse9"), None);
}

#[test]
fn plain_code_runs_under_every_dispatch() {
    struct Sum<'a>(&'a [f64]);
    impl Kernel for Sum<'_> {
        type Output = f64;
        #[inline(always)]
        fn run<V: Lane>(self) -> f64 {
            self.0.iter().map(|x| x.mul_add(2.0, 1.0)).sum()
        }
    }
    let xs: Vec<f64> = (0..100).map(|i| i as f64 * 0.37).collect();
    let want: f64 = xs.iter().map(|x| x.mul_add(2.0, 1.0)).sum();
    for isa in Isa::available() {
        assert_eq!(
            Arch::new(isa).unwrap().dispatch(Sum(&xs)).to_bits(),
            want.to_bits()
        );
    }
}

#[test]
fn the_counting_lane_tallies_flops_and_computes_like_the_others() {
    use wsmap_simd::Counting;
    struct Ops<'a>(&'a [f64], &'a mut [f64]);
    impl Kernel for Ops<'_> {
        type Output = ();
        fn run<V: Lane>(self) {
            let a = V::load(self.0);
            // f64 flops per lane: 2 (fused) + 1 + 1 + 1 + 1; the f32 side: 1 + 1.
            let r = a.mul_add(a, a) + a * a - a.sqrt();
            let f = a.to_f32();
            let g = (f + f).sqrt();
            (r + V::from_f32(g) * V::splat(0.0)).store(self.1);
        }
    }
    let xs: Vec<f64> = (0..8).map(|i| 0.5 + i as f64).collect();
    let mut want = vec![0.0; 8];
    Arch::portable().dispatch(Ops(&xs, &mut want));
    Counting::take();
    let mut got = vec![0.0; 8];
    Ops(&xs, &mut got).run::<Counting>();
    // + the final multiply and add: 8 f64 flops per lane in all.
    assert_eq!(Counting::take(), (8 * 8, 8 * 2));
    assert_eq!(got, want);
    assert_eq!(Counting::take(), (0, 0));
}

#[test]
fn the_fma_peak_is_a_positive_rate_on_every_path() {
    for arch in Isa::available().into_iter().filter_map(Arch::new) {
        let p = wsmap_simd::fma_peak(arch, 0.01);
        assert!(p.is_finite() && p > 1e6, "{arch:?}: {p}");
    }
}
