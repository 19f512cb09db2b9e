//! Sobol' direction numbers for dimensions 2 ..= 32.
//!
//! Source: S. Joe and F. Y. Kuo, file `new-joe-kuo-6.21201` (direction numbers with the
//! "property A′ for 2-D projections" search, 21201 dimensions), described in
//! S. Joe and F. Y. Kuo, "Constructing Sobol sequences with better two-dimensional
//! projections", SIAM J. Sci. Comput. 30 (2008) 2635–2654, and distributed from
//! <https://web.maths.unsw.edu.au/~fkuo/sobol/> under a BSD-style licence:
//!
//! > Copyright (c) 2008, Frances Y. Kuo and Stephen Joe. All rights reserved.
//! > Redistribution and use in source and binary forms, with or without modification, are
//! > permitted provided that the following conditions are met: redistributions of source code
//! > must retain the above copyright notice, this list of conditions and the following
//! > disclaimer; redistributions in binary form must reproduce the above copyright notice, this
//! > list of conditions and the following disclaimer in the documentation and/or other
//! > materials provided with the distribution; neither the names of the copyright holders nor
//! > the names of its contributors may be used to endorse or promote products derived from this
//! > software without specific prior written permission. THIS SOFTWARE IS PROVIDED BY THE
//! > COPYRIGHT HOLDERS AND CONTRIBUTORS "AS IS" AND ANY EXPRESS OR IMPLIED WARRANTIES ARE
//! > DISCLAIMED.
//!
//! Each row is `(d, s, a, m_1 .. m_s)` exactly as in the file: `s` is the degree of the
//! primitive polynomial `x^s + a_1 x^{s−1} + … + a_{s−1} x + 1` whose inner coefficients are
//! the bits of `a` (`a_1` most significant), and `m_i` are the initial direction integers.
//! Dimension 1 is not in the file: all its `m_i` are 1 (the van der Corput sequence).

/// `(d, s, a, m)` rows of `new-joe-kuo-6.21201` for d = 2 ..= 32.
pub(crate) const JOE_KUO: [(u32, u32, u32, &[u32]); 31] = [
    (2, 1, 0, &[1]),
    (3, 2, 1, &[1, 3]),
    (4, 3, 1, &[1, 3, 1]),
    (5, 3, 2, &[1, 1, 1]),
    (6, 4, 1, &[1, 1, 3, 3]),
    (7, 4, 4, &[1, 3, 5, 13]),
    (8, 5, 2, &[1, 1, 5, 5, 17]),
    (9, 5, 4, &[1, 1, 5, 5, 5]),
    (10, 5, 7, &[1, 1, 7, 11, 19]),
    (11, 5, 11, &[1, 1, 5, 1, 1]),
    (12, 5, 13, &[1, 1, 1, 3, 11]),
    (13, 5, 14, &[1, 3, 5, 5, 31]),
    (14, 6, 1, &[1, 3, 3, 9, 7, 49]),
    (15, 6, 13, &[1, 1, 1, 15, 21, 21]),
    (16, 6, 16, &[1, 3, 1, 13, 27, 49]),
    (17, 6, 19, &[1, 1, 1, 15, 7, 5]),
    (18, 6, 22, &[1, 3, 1, 15, 13, 25]),
    (19, 6, 25, &[1, 1, 5, 5, 19, 61]),
    (20, 7, 1, &[1, 3, 7, 11, 23, 15, 103]),
    (21, 7, 4, &[1, 3, 7, 13, 13, 15, 69]),
    (22, 7, 7, &[1, 1, 3, 13, 7, 35, 63]),
    (23, 7, 8, &[1, 3, 5, 9, 1, 25, 53]),
    (24, 7, 14, &[1, 3, 1, 13, 9, 35, 107]),
    (25, 7, 19, &[1, 3, 1, 5, 27, 61, 31]),
    (26, 7, 21, &[1, 1, 5, 11, 19, 41, 61]),
    (27, 7, 28, &[1, 3, 5, 3, 3, 13, 69]),
    (28, 7, 31, &[1, 1, 7, 13, 1, 19, 1]),
    (29, 7, 32, &[1, 3, 7, 5, 13, 19, 59]),
    (30, 7, 37, &[1, 1, 3, 9, 25, 29, 41]),
    (31, 7, 41, &[1, 3, 5, 13, 23, 1, 55]),
    (32, 7, 42, &[1, 3, 7, 3, 13, 59, 17]),
];

/// The 32 direction numbers `V_1 .. V_32` (as 32-bit fractions, `V_k = m_k · 2^{32−k}`) of
/// dimension `d` (0-based), from the recurrence of Bratley & Fox / Joe & Kuo:
/// `m_k = 2a_1 m_{k−1} ⊕ 4a_2 m_{k−2} ⊕ … ⊕ 2^{s−1}a_{s−1} m_{k−s+1} ⊕ 2^s m_{k−s} ⊕ m_{k−s}`.
pub(crate) fn direction_numbers(d: usize) -> [u32; 32] {
    let mut v = [0u32; 32];
    if d == 0 {
        for (k, vk) in v.iter_mut().enumerate() {
            *vk = 1 << (31 - k);
        }
        return v;
    }
    let (_, s, a, m) = JOE_KUO[d - 1];
    let s = s as usize;
    for k in 0..s {
        v[k] = m[k] << (31 - k);
    }
    for k in s..32 {
        let mut x = v[k - s] ^ (v[k - s] >> s);
        for l in 1..s {
            if (a >> (s - 1 - l)) & 1 == 1 {
                x ^= v[k - l];
            }
        }
        v[k] = x;
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether `x^s + … + 1` (bits of `p`, degree `s`) is primitive over GF(2): the order of `x`
    /// modulo `p` is `2^s − 1`.
    fn primitive(p: u32, s: u32) -> bool {
        let period = (1u32 << s) - 1;
        let mut r = 1u32; // x^0 mod p
        for k in 1..=period {
            r <<= 1;
            if r & (1 << s) != 0 {
                r ^= p;
            }
            if r == 1 {
                return k == period;
            }
        }
        false
    }

    /// Catches transcription slips in the table: rows numbered in order, every polynomial
    /// primitive, each degree's polynomials in increasing `a` with none missing (the file lists
    /// all primitive polynomials of a degree before the next), and every `m_k` odd and `< 2^k`.
    #[test]
    fn table_is_consistent() {
        let mut prev = (0u32, 0u32);
        let mut per_degree = [0u32; 8];
        for (i, &(d, s, a, m)) in JOE_KUO.iter().enumerate() {
            assert_eq!(d as usize, i + 2);
            assert_eq!(m.len(), s as usize, "d = {d}");
            assert!(a < 1 << (s - 1), "d = {d}");
            assert!(primitive((1 << s) | (a << 1) | 1, s), "d = {d}");
            assert!((s, a) > prev, "d = {d}: out of order");
            prev = (s, a);
            per_degree[s as usize] += 1;
            for (k, &mk) in m.iter().enumerate() {
                assert!(mk % 2 == 1 && mk < 1 << (k + 1), "d = {d}, m_{}", k + 1);
            }
        }
        // Number of primitive polynomials of degree s: φ(2^s − 1) / s.
        assert_eq!(&per_degree[1..7], &[1, 1, 2, 2, 6, 6]);
        for s in 1..=6u32 {
            let all = (0..1u32 << (s - 1))
                .filter(|&a| primitive((1 << s) | (a << 1) | 1, s))
                .count() as u32;
            assert_eq!(all, per_degree[s as usize], "degree {s}");
        }
    }

    #[test]
    fn first_direction_numbers() {
        // Dimension 2 (x + 1): V = .1, .11, .101, .1111 …
        let v = direction_numbers(1);
        assert_eq!(v[0], 0x8000_0000);
        assert_eq!(v[1], 0xC000_0000);
        assert_eq!(v[2], 0xA000_0000);
        assert_eq!(v[3], 0xF000_0000);
        for d in 0..32 {
            let v = direction_numbers(d);
            for (k, vk) in v.iter().enumerate() {
                // V_{k+1} = m_{k+1} · 2^{31−k} with m odd: lowest set bit at 31 − k.
                assert_eq!(vk.trailing_zeros() as usize, 31 - k, "d = {d}, k = {k}");
            }
        }
    }
}
