//! Exact sums of `f64` values: the map's sums are the same bits whatever the order of the
//! additions, so a job split into shards (or chunks, or threads) and merged gives the numbers
//! of one uninterrupted run, and every mean is the correctly rounded exact sum divided by its
//! count.
//!
//! Two tiers. A [`Window`] holds `m · 2^(e − 1074)` with a 128-bit `m`: adding a value whose
//! bits fit beside the others (a dynamic range of about 2^70 within one sum) is a shift and an
//! integer add, cheap enough for the voxel table's per-sample update. A value that does not
//! fit spills the window into a [`BigSum`], a fixed-point integer over the whole `f64` range
//! (2176 bits, two's complement), which is exact for any values (Kulisch's long accumulator;
//! see also Neal, "Fast exact summation using small and large superaccumulators", 2015).
//! Every operation is exact, so the value of a sum — though not its representation — is
//! independent of order, and so is [`ExactSum::value`], its correct rounding.

/// 64-bit words of a [`BigSum`]: bit 0 is 2^−1074 (the least subnormal), the largest `f64`
/// ends at bit 2097, and the rest is headroom for 2^64 additions and the sign.
const WORDS: usize = 34;

/// Bits a [`Window`] keeps below its first value: values down to 2^−40 of it add in place;
/// 128 − 53 − 40 = 35 bits above it are left for larger values and the count.
const WINDOW_SLACK: u32 = 40;

/// A finite non-zero `f64` as `mantissa · 2^(position − 1074)` (the stored 53-bit mantissa:
/// values of one magnitude share a position, which keeps a window's branches predictable).
/// `None` for ±0 (adds nothing). Non-finite values must not reach it.
#[inline(always)]
fn split(x: f64) -> Option<(bool, u64, u32)> {
    let bits = x.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as u32;
    debug_assert!(biased != 0x7ff);
    let fraction = bits & ((1 << 52) - 1);
    let (m, p) = if biased == 0 {
        (fraction, 0)
    } else {
        (fraction | 1 << 52, biased - 1)
    };
    if m == 0 {
        return None;
    }
    Some((bits >> 63 != 0, m, p))
}

/// `2^k` for `k` in the normal range; infinity above it.
fn pow2(k: i32) -> f64 {
    if k > 1023 {
        f64::INFINITY
    } else {
        debug_assert!(k >= -1022);
        f64::from_bits(((k + 1023) as u64) << 52)
    }
}

/// An exact fixed-point integer over the whole `f64` range: `Σ words[i] · 2^(64 i − 1074)`,
/// two's complement.
#[derive(Clone, PartialEq, Eq)]
pub struct BigSum {
    words: [u64; WORDS],
}

impl Default for BigSum {
    fn default() -> Self {
        Self { words: [0; WORDS] }
    }
}

impl std::fmt::Debug for BigSum {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "BigSum({:?})", self.to_f64())
    }
}

impl BigSum {
    /// Adds `m · 2^(p − 1074)` (negated when `negative`).
    fn add_parts(&mut self, negative: bool, m: u128, p: u32) {
        let (word, shift) = ((p / 64) as usize, p % 64);
        // m < 2^128 shifted by < 64: three words.
        let parts = [
            (m << shift) as u64,
            ((m >> 1) >> (63 - shift)) as u64,
            if shift == 0 {
                0
            } else {
                (m >> (128 - shift)) as u64
            },
        ];
        if negative {
            let mut borrow = false;
            for (i, w) in self.words[word..].iter_mut().enumerate() {
                let part = parts.get(i).copied().unwrap_or(0);
                let (d, b1) = w.overflowing_sub(part);
                let (d, b2) = d.overflowing_sub(borrow as u64);
                *w = d;
                borrow = b1 || b2;
                if !borrow && i >= 2 {
                    break;
                }
            }
        } else {
            let mut carry = false;
            for (i, w) in self.words[word..].iter_mut().enumerate() {
                let part = parts.get(i).copied().unwrap_or(0);
                let (s, c1) = w.overflowing_add(part);
                let (s, c2) = s.overflowing_add(carry as u64);
                *w = s;
                carry = c1 || c2;
                if !carry && i >= 2 {
                    break;
                }
            }
        }
    }

    /// Adds a finite `x` exactly.
    pub fn add_f64(&mut self, x: f64) {
        debug_assert!(x.is_finite());
        if let Some((negative, m, p)) = split(x) {
            self.add_parts(negative, m as u128, p);
        }
    }

    /// Adds `other` exactly.
    pub fn add(&mut self, other: &BigSum) {
        let mut carry = false;
        for (w, o) in self.words.iter_mut().zip(&other.words) {
            let (s, c1) = w.overflowing_add(*o);
            let (s, c2) = s.overflowing_add(carry as u64);
            *w = s;
            carry = c1 || c2;
        }
    }

    fn is_negative(&self) -> bool {
        self.words[WORDS - 1] >> 63 != 0
    }

    /// The value, correctly rounded to the nearest `f64` (ties to even; ±infinity past the
    /// largest finite value).
    pub fn to_f64(&self) -> f64 {
        let mut words = self.words;
        let negative = self.is_negative();
        if negative {
            // Two's complement negation: invert and add one.
            let mut carry = true;
            for w in &mut words {
                let (s, c) = (!*w).overflowing_add(carry as u64);
                *w = s;
                carry = c;
            }
        }
        let Some(top) = words.iter().rposition(|&w| w != 0) else {
            return 0.0;
        };
        let magnitude = if top == 0 {
            // Below 2^−1010: a 64-bit integer times 2^−1074, rounded once by the conversion
            // (exactly a subnormal or normal).
            words[0] as f64 * f64::from_bits(1)
        } else {
            // The 64 bits from the leading one down, the lowest jammed with every bit below
            // them (a sticky bit under the rounding position), rounded once by the conversion.
            let lz = words[top].leading_zeros();
            let pair = (words[top] as u128) << 64 | words[top - 1] as u128;
            let mut x = ((pair << lz) >> 64) as u64;
            let sticky = words[top - 1] << lz != 0 || words[..top - 1].iter().any(|&w| w != 0);
            x |= sticky as u64;
            // Leading bit t ≥ 64; x ∈ [2^63, 2^64): scale to [1, 2], then by 2^(t − 1074).
            let t = (top * 64 + 63 - lz as usize) as i32;
            (x as f64 * pow2(-63)) * pow2(t - 1074)
        };
        if negative {
            -magnitude
        } else {
            magnitude
        }
    }

    fn is_zero(&self) -> bool {
        self.words.iter().all(|&w| w == 0)
    }
}

/// `m · 2^(e − 1074)`, `m` a 128-bit unsigned integer: the cheap tier of an exact sum of
/// non-negative values. Laid out as two words and a position so that it packs into a voxel
/// slot.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C)]
pub struct Window {
    lo: u64,
    hi: u64,
    /// Bit position of `m`'s bit 0 (meaningless while `m` is zero).
    e: u32,
}

impl Window {
    pub const ZERO: Window = Window { lo: 0, hi: 0, e: 0 };

    fn m(&self) -> u128 {
        (self.hi as u128) << 64 | self.lo as u128
    }

    fn set(&mut self, m: u128, e: u32) {
        self.lo = m as u64;
        self.hi = (m >> 64) as u64;
        self.e = e;
    }

    /// Adds `m · 2^(p − 1074)` if the result fits; otherwise leaves the window as it was and
    /// returns `false`.
    #[inline(always)]
    fn try_add_parts(&mut self, m: u128, p: u32) -> bool {
        let cur = self.m();
        if cur == 0 {
            // Room below the first value (WINDOW_SLACK bits), so that smaller ones add without
            // moving the window: the common case stays one shift and one add.
            let s = WINDOW_SLACK.min(p).min(m.leading_zeros());
            self.set(m << s, p - s);
            return true;
        }
        let (sum, e) = if p >= self.e {
            let d = p - self.e;
            if d >= 128 || m.leading_zeros() < d {
                return false;
            }
            match cur.checked_add(m << d) {
                Some(s) => (s, self.e),
                None => return false,
            }
        } else {
            let d = self.e - p;
            if cur.leading_zeros() < d {
                return false;
            }
            match (cur << d).checked_add(m) {
                Some(s) => (s, p),
                None => return false,
            }
        };
        self.set(sum, e);
        true
    }

    /// Adds a non-negative finite `x` if it fits (see [`Window::try_add_parts`]); `false` for
    /// a value that does not fit or is negative (the caller adds it to a [`BigSum`]).
    #[inline(always)]
    pub fn try_add(&mut self, x: f64) -> bool {
        if !x.is_finite() {
            return false;
        }
        match split(x) {
            None => true,
            Some((false, m, p)) => self.try_add_parts(m as u128, p),
            Some((true, ..)) => false,
        }
    }

    /// Adds `other` if it fits.
    pub fn try_add_window(&mut self, other: &Window) -> bool {
        other.m() == 0 || self.try_add_parts(other.m(), other.e)
    }

    /// Adds a finite `x` that [`Window::try_add`] refused: a negative one into `big`, else the
    /// window into `big` and `x` into the emptied window. The window's value plus `big`'s grows
    /// by exactly `x`.
    pub fn add_spilling(&mut self, x: f64, big: &mut BigSum) {
        if x < 0.0 {
            big.add_f64(x);
        } else {
            self.spill(big);
            let fits = self.try_add(x);
            debug_assert!(fits);
        }
    }

    /// Moves the window's value into `big` and empties it.
    pub fn spill(&mut self, big: &mut BigSum) {
        if self.m() != 0 {
            big.add_parts(false, self.m(), self.e);
        }
        *self = Self::default();
    }

    pub fn is_empty(&self) -> bool {
        self.m() == 0
    }

    /// The value, correctly rounded.
    pub fn to_f64(&self) -> f64 {
        let mut big = BigSum::default();
        let mut w = *self;
        w.spill(&mut big);
        big.to_f64()
    }
}

/// An exact sum: a [`Window`] with a [`BigSum`] for what does not fit. Non-finite values
/// are summed apart (IEEE rules: the value is then ±infinity or NaN).
#[derive(Clone, Debug, Default)]
pub struct ExactSum {
    window: Window,
    big: Option<Box<BigSum>>,
    /// The sum of the non-finite values added (0 while there are none).
    special: f64,
}

impl PartialEq for ExactSum {
    /// Equal values (not representations).
    fn eq(&self, other: &Self) -> bool {
        self.special.to_bits() == other.special.to_bits() && self.canonical() == other.canonical()
    }
}

impl ExactSum {
    /// Adds `x` exactly.
    #[inline(always)]
    pub fn add(&mut self, x: f64) {
        if !self.window.try_add(x) {
            self.add_slow(x);
        }
    }

    /// Adds `m · 2^(p − 1074)` exactly.
    fn add_parts(&mut self, m: u128, p: u32) {
        if !self.window.try_add_parts(m, p) {
            let big = self.big.get_or_insert_with(Box::default);
            big.add_parts(false, m, p);
        }
    }

    #[cold]
    fn add_slow(&mut self, x: f64) {
        if !x.is_finite() {
            self.special += x;
            return;
        }
        let big = self.big.get_or_insert_with(Box::default);
        self.window.add_spilling(x, big);
    }

    /// Adds `other` exactly.
    pub fn add_sum(&mut self, other: &ExactSum) {
        if !self.window.try_add_window(&other.window) {
            let big = self.big.get_or_insert_with(Box::default);
            self.window.spill(big);
            self.window = other.window;
        }
        if let Some(b) = &other.big {
            self.big.get_or_insert_with(Box::default).add(b);
        }
        self.special += other.special;
    }

    /// Builds a sum from its two tiers (a voxel slot's window and its spill).
    pub fn from_parts(window: Window, big: Option<&BigSum>) -> Self {
        Self {
            window,
            big: big.filter(|b| !b.is_zero()).map(|b| Box::new(b.clone())),
            special: 0.0,
        }
    }

    /// Both tiers in one long accumulator.
    fn canonical(&self) -> BigSum {
        let mut all = self.big.as_deref().cloned().unwrap_or_default();
        let mut w = self.window;
        w.spill(&mut all);
        all
    }

    pub fn window(&self) -> &Window {
        &self.window
    }

    pub fn big(&self) -> Option<&BigSum> {
        self.big.as_deref()
    }

    /// The exact sum, correctly rounded to `f64`.
    pub fn value(&self) -> f64 {
        let exact = match &self.big {
            None => self.window.to_f64(),
            Some(_) => self.canonical().to_f64(),
        };
        if self.special == 0.0 {
            exact
        } else {
            self.special
        }
    }

    /// Little-endian bytes: the sum of the non-finite values (f64), the window (lo, hi, e),
    /// then a flag and the big tier's words from the lowest non-zero one:
    /// `[1][first: u8][count: u8][words…]`, or `[0]`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.special.to_le_bytes());
        out.extend_from_slice(&self.window.lo.to_le_bytes());
        out.extend_from_slice(&self.window.hi.to_le_bytes());
        out.extend_from_slice(&self.window.e.to_le_bytes());
        match self.big.as_deref().filter(|b| !b.is_zero()) {
            None => out.push(0),
            Some(b) => {
                let first = b.words.iter().position(|&w| w != 0).unwrap_or(0);
                let last = b.words.iter().rposition(|&w| w != 0).unwrap_or(0);
                out.push(1);
                out.push(first as u8);
                out.push((last - first + 1) as u8);
                for w in &b.words[first..=last] {
                    out.extend_from_slice(&w.to_le_bytes());
                }
            }
        }
    }

    /// Reads what [`ExactSum::encode`] wrote from the front of `bytes`, advancing it.
    pub fn decode(bytes: &mut &[u8]) -> Option<Self> {
        fn take<'a>(bytes: &mut &'a [u8], n: usize) -> Option<&'a [u8]> {
            let (head, rest) = bytes.split_at_checked(n)?;
            *bytes = rest;
            Some(head)
        }
        let u64_at = |b: &[u8]| u64::from_le_bytes(b.try_into().expect("8 bytes"));
        let special = f64::from_bits(u64_at(take(bytes, 8)?));
        let lo = u64_at(take(bytes, 8)?);
        let hi = u64_at(take(bytes, 8)?);
        let e = u32::from_le_bytes(take(bytes, 4)?.try_into().ok()?);
        let window = Window { lo, hi, e };
        // Positions of f64 bits end at 2045 (and a window's never grow).
        if window.m() != 0 && e > 2045 {
            return None;
        }
        let big = match take(bytes, 1)?[0] {
            0 => None,
            1 => {
                let head = take(bytes, 2)?;
                let (first, count) = (head[0] as usize, head[1] as usize);
                if count == 0 || first + count > WORDS {
                    return None;
                }
                let mut b = BigSum::default();
                for (i, w) in take(bytes, 8 * count)?.chunks_exact(8).enumerate() {
                    b.words[first + i] = u64_at(w);
                }
                Some(Box::new(b))
            }
            _ => return None,
        };
        Some(Self {
            window,
            big,
            special,
        })
    }
}

/// Values added per exponent bucket before a flush: 2^11 mantissas of < 2^53 fit a `u64`.
const BUCKET_ADDS: u32 = 1 << 11;

/// A faster front for an [`ExactSum`] fed many values: each non-negative value's mantissa is
/// added to a `u64` bucket for its exponent (a shift, a mask and an add, no branch on the
/// data), and the buckets go into the sum every [`BUCKET_ADDS`] values and on
/// [`BucketSum::flush`] — exact, so the sum's value is the same as adding the values one by one.
#[derive(Clone, Debug)]
pub struct BucketSum {
    /// By biased exponent (0 = subnormals, which share exponent 1's scale).
    buckets: Box<[u64; 2048]>,
    /// The range of buckets touched since the last flush.
    lo: usize,
    hi: usize,
    adds: u32,
}

impl Default for BucketSum {
    fn default() -> Self {
        Self {
            buckets: Box::new([0; 2048]),
            lo: usize::MAX,
            hi: 0,
            adds: 0,
        }
    }
}

impl BucketSum {
    /// Adds `x` to `sum` (through a bucket when `x` is finite and not negative).
    #[inline(always)]
    pub fn add(&mut self, x: f64, sum: &mut ExactSum) {
        let bits = x.to_bits();
        let biased = (bits >> 52) as usize;
        // Sign bit set (negative) or all exponent bits (non-finite): straight into the sum.
        if biased >= 0x7ff {
            sum.add(x);
            return;
        }
        let m = (bits & ((1 << 52) - 1)) | ((biased != 0) as u64) << 52;
        self.buckets[biased] += m;
        self.lo = self.lo.min(biased);
        self.hi = self.hi.max(biased);
        self.adds += 1;
        if self.adds == BUCKET_ADDS {
            self.flush(sum);
        }
    }

    /// Moves the buckets into `sum`.
    pub fn flush(&mut self, sum: &mut ExactSum) {
        if self.lo <= self.hi {
            for e in self.lo..=self.hi {
                let m = std::mem::take(&mut self.buckets[e]);
                if m != 0 {
                    sum.add_parts(m as u128, e.max(1) as u32 - 1);
                }
            }
        }
        self.lo = usize::MAX;
        self.hi = 0;
        self.adds = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The long accumulator alone (checked against the hardware and integers below).
    fn reference(xs: &[f64]) -> f64 {
        let mut big = BigSum::default();
        for &x in xs {
            big.add_f64(x);
        }
        big.to_f64()
    }

    #[test]
    fn rounds_like_the_hardware_for_two_values() {
        // a + b is correctly rounded by the FPU: the reference for any two values.
        let mut x = 0.3f64;
        for _ in 0..20_000 {
            x = (x * 3.7 + 0.31).fract();
            let a = (x - 0.5) * 10f64.powf(40.0 * x - 20.0);
            let b = (0.7 - x) * 10f64.powf(30.0 * (1.0 - x) - 15.0);
            let mut s = ExactSum::default();
            s.add(a);
            s.add(b);
            assert_eq!(s.value().to_bits(), (a + b).to_bits(), "{a:e} + {b:e}");
            let mut big = BigSum::default();
            big.add_f64(a);
            big.add_f64(b);
            assert_eq!(big.to_f64().to_bits(), (a + b).to_bits(), "{a:e} + {b:e}");
        }
    }

    #[test]
    fn extremes_and_cancellation() {
        let tiny = f64::from_bits(1);
        let cases: &[(&[f64], f64)] = &[
            (&[], 0.0),
            (&[0.0, -0.0], 0.0),
            (&[1e300, 1.0, -1e300], 1.0),
            (&[f64::MAX, f64::MAX, -f64::MAX], f64::MAX),
            (&[f64::MAX, f64::MAX], f64::INFINITY),
            (&[-f64::MAX, -f64::MAX], f64::NEG_INFINITY),
            (&[tiny, tiny, tiny], 3.0 * tiny),
            (&[f64::MIN_POSITIVE, -tiny], f64::MIN_POSITIVE - tiny),
            (&[1.0, 1e-300, -1.0], 1e-300),
            // 1 + 2^−53 + 2^−53: the plain left-to-right sum rounds to 1 twice.
            (
                &[1.0, 1.1102230246251565e-16, 1.1102230246251565e-16],
                1.0000000000000002,
            ),
            (&[-5.0, 2.0], -3.0),
            (&[1.0, f64::INFINITY, 2.0], f64::INFINITY),
        ];
        for (xs, want) in cases {
            let mut s = ExactSum::default();
            for &x in *xs {
                s.add(x);
            }
            assert_eq!(s.value().to_bits(), want.to_bits(), "{xs:?}");
            if xs.iter().all(|x| x.is_finite()) {
                assert_eq!(reference(xs).to_bits(), want.to_bits(), "{xs:?}");
            }
        }
    }

    #[test]
    fn a_window_spills_what_does_not_fit() {
        let mut w = Window::default();
        assert!(w.try_add(1.0));
        assert!(w.try_add(2f64.powi(-60)));
        assert!(
            !w.try_add(2f64.powi(100)),
            "2^100 over a sum with bits at 2^-60"
        );
        assert!(!w.try_add(-1.0));
        assert_eq!(w.to_f64(), 1.0 + 2f64.powi(-60));
    }

    fn value() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => 0.0..1.0f64,
            2 => (-300i32..300, 0.0..1.0f64).prop_map(|(e, m)| m * 2f64.powi(e)),
            1 => (-1074i32..-1000).prop_map(|e| 2f64.powi(e)),
            1 => any::<f64>().prop_filter("finite", |x| x.is_finite()),
            1 => Just(0.0),
        ]
    }

    proptest! {
        // Through buckets (flushed every 2048 and at the end) as one by one: the same value.
        #[test]
        fn buckets_give_the_sum_of_the_values(
            xs in proptest::collection::vec(value(), 0..5000),
            negative in proptest::collection::vec(-1e3..0.0f64, 0..5),
        ) {
            let mut all = xs.clone();
            all.extend(&negative);
            all.push(f64::INFINITY.min(1e308));
            let (mut direct, mut through) = (ExactSum::default(), ExactSum::default());
            let mut b = BucketSum::default();
            for &x in &all {
                direct.add(x);
                b.add(x, &mut through);
            }
            b.flush(&mut through);
            prop_assert_eq!(through.value().to_bits(), direct.value().to_bits());
            prop_assert_eq!(through.value().to_bits(), reference(&all).to_bits());
        }

        // Order and grouping do not change a sum's value: in order, reversed, and split at
        // any point into two sums merged.
        #[test]
        fn order_and_splits_do_not_change_the_value(
            xs in proptest::collection::vec(value(), 0..200),
            cut in 0usize..200,
        ) {
            let sum = |v: &mut dyn Iterator<Item = &f64>| {
                let mut s = ExactSum::default();
                for &x in v {
                    s.add(x);
                }
                s
            };
            let forward = sum(&mut xs.iter());
            let backward = sum(&mut xs.iter().rev());
            let cut = cut.min(xs.len());
            let mut merged = sum(&mut xs[..cut].iter());
            merged.add_sum(&sum(&mut xs[cut..].iter()));
            let want = reference(&xs);
            prop_assert_eq!(forward.value().to_bits(), want.to_bits());
            prop_assert_eq!(backward.value().to_bits(), want.to_bits());
            prop_assert_eq!(merged.value().to_bits(), want.to_bits());
            let mut bytes = Vec::new();
            merged.encode(&mut bytes);
            let mut view = &bytes[..];
            let back = ExactSum::decode(&mut view).expect("decodes");
            prop_assert!(view.is_empty());
            prop_assert_eq!(back.value().to_bits(), want.to_bits());
        }

        // Sums of values within a range an i128 holds, against integer arithmetic.
        #[test]
        fn matches_integer_arithmetic(ms in proptest::collection::vec(-(1i64 << 52)..(1i64 << 52), 0..300)) {
            // Each value is m · 2^−30: the exact sum is Σm · 2^−30 with Σm in an i128.
            let total: i128 = ms.iter().map(|&m| m as i128).sum();
            let mut s = ExactSum::default();
            for &m in &ms {
                s.add(m as f64 * 2f64.powi(-30));
            }
            prop_assert_eq!(s.value().to_bits(), (total as f64 * 2f64.powi(-30)).to_bits());
        }
    }
}
