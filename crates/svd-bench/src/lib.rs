//! The benchmark runner and the accuracy harness of the wsmap-svd backends, behind
//! `wsmap bench svd`; kept out of wsmap-svd so that the production crate carries neither their
//! code nor their JSON dependency.
//!
//! - [`run`]: time per matrix on one thread and on all threads, throughput, and accuracy on
//!   random and graded matrices, as a table, CSV or JSON ([`Report`]).
//! - [`harness`]: test matrices with known structure, double-double reference singular values
//!   and per-backend error reports.
//!
//! Backends are named as [`wsmap_svd::resolve`] names them ([`wsmap_svd::names`]).

mod bench;
mod dd;
pub mod harness;

pub use bench::{default_backends, run, BenchError, BenchOptions, Report, Row};

/// Left-aligned first column, right-aligned numbers, two spaces between columns.
pub(crate) fn align(header: &[&str], body: &[Vec<String>]) -> String {
    let cols = header.len();
    let mut width: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in body {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let mut out = String::new();
    let line = |out: &mut String, cells: &mut dyn Iterator<Item = &str>| {
        for (i, c) in cells.enumerate() {
            let pad = width[i] - c.chars().count();
            if i == 0 {
                out.push_str(c);
                out.push_str(&" ".repeat(pad));
            } else {
                out.push_str("  ");
                out.push_str(&" ".repeat(pad));
                out.push_str(c);
            }
            if i + 1 == cols {
                out.push('\n');
            }
        }
    };
    line(&mut out, &mut header.iter().copied());
    let total: usize = width.iter().sum::<usize>() + 2 * (cols - 1);
    out.push_str(&"-".repeat(total));
    out.push('\n');
    for r in body {
        line(&mut out, &mut r.iter().map(String::as_str));
    }
    out
}
