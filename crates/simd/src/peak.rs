//! The core's fused multiply-add throughput, measured: the yardstick for a kernel's flop rate.

use std::hint::black_box;
use std::time::Instant;

use crate::{Arch, Kernel, Lane};

/// `C` independent chains `acc ← acc · x + y` for `iters` rounds: FMA throughput, not latency,
/// once `C` vectors cover latency × FMA ports.
struct Chains<const C: usize> {
    iters: u64,
}

impl<const C: usize> Kernel for Chains<C> {
    type Output = (f64, usize);
    #[inline(always)]
    fn run<V: Lane>(self) -> (f64, usize) {
        // Values that stay finite and normal: acc·x + y converges to y/(1 − x).
        let x = V::splat(black_box(0.999_999));
        let y = V::splat(black_box(1e-6));
        let mut acc = [V::splat(1.0); C];
        for (i, a) in acc.iter_mut().enumerate() {
            *a = V::splat(1.0 + i as f64 * 1e-3);
        }
        for _ in 0..self.iters {
            for a in acc.iter_mut() {
                *a = a.mul_add(x, y);
            }
        }
        let mut sum = 0.0;
        for a in acc {
            sum += black_box(a).lane0();
        }
        (sum, V::LANES)
    }
}

/// Best rate over a few chain counts (register files differ: 16 `ymm`, 32 `zmm` or `q`).
fn rate<const C: usize>(arch: Arch, iters: u64) -> f64 {
    let t = Instant::now();
    let (sum, lanes) = arch.dispatch(Chains::<C> { iters });
    let s = t.elapsed().as_secs_f64();
    black_box(sum);
    (2 * C as u64 * lanes as u64 * iters) as f64 / s
}

/// Double-precision flops per second (an FMA counts 2) that one thread reaches on `arch` with
/// nothing but independent fused multiply-adds: best of several runs of about `seconds` in all.
pub fn fma_peak(arch: Arch, seconds: f64) -> f64 {
    let iters = 200_000u64;
    let mut best = 0.0f64;
    let start = Instant::now();
    loop {
        best = best
            .max(rate::<4>(arch, iters))
            .max(rate::<6>(arch, iters))
            .max(rate::<8>(arch, iters))
            .max(rate::<12>(arch, iters));
        if start.elapsed().as_secs_f64() >= seconds {
            return best;
        }
    }
}
