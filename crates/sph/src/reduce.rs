//! Reductions whose result does not depend on the number of threads: the
//! index range is cut into fixed chunks, each summed in order, and the chunk
//! sums added in order. (rayon's `sum` splits adaptively, so its rounding can
//! change from run to run.)
//!
//! The search for the first index that fails a test is chunked the same way,
//! for speed: rayon's `find_first` over an index range took 570 us for 48k
//! particles and 11 ms for 1M on this machine's two threads (it consults
//! the best index found so far at every item), against 80 us and 1.4 ms
//! for [`first_where`] and 90 us and 2.8 ms for a serial loop.

use rayon::prelude::*;

/// The fixed chunk the reductions (and the passes that sum as they go) cut 0..n into.
pub(crate) const CHUNK: usize = 4096;

/// Sum of `f(i)` for i in 0..n, bit-identical for any thread count.
pub fn sum_by(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    let partial: Vec<f64> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).map(&f).sum::<f64>())
        .collect();
    partial.into_iter().sum()
}

/// The smallest i in 0..n with `f(i)`, if any: each chunk searched in
/// order, the chunks in parallel.
pub fn first_where(n: usize, f: impl Fn(usize) -> bool + Sync) -> Option<usize> {
    (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .filter_map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).find(|&i| f(i)))
        .min()
}

/// Largest `f(i)` for i in 0..n (0 when n = 0); max is order independent.
pub fn max_by(n: usize, f: impl Fn(usize) -> f64 + Sync + Send) -> f64 {
    (0..n).into_par_iter().map(f).reduce(|| 0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_where_finds_the_smallest_index_in_any_chunk() {
        let n = 5 * CHUNK + 3;
        assert_eq!(first_where(n, |_| false), None);
        assert_eq!(first_where(0, |_| true), None);
        for first in [0, 1, CHUNK - 1, CHUNK, 3 * CHUNK + 7, n - 1] {
            // Every later index also passes, in this chunk and later ones.
            assert_eq!(
                first_where(n, |i| i >= first && i % 2 == first % 2),
                Some(first)
            );
        }
    }
}
