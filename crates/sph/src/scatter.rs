//! Parallel writes through a list of indices that is strictly ascending (the
//! active boundary: boundary particles sorted by cell, listed cell by cell).
//!
//! The list is cut into fixed chunks; because it ascends, chunk k's indices
//! all lie in `[first_k, first_{k+1})`, so each chunk gets that slice of every
//! array it writes, and no two chunks touch the same element. Each element
//! is written by the same arithmetic as in a serial loop: the result does
//! not depend on the number of threads.

use rayon::prelude::*;
use std::ops::Range;

const CHUNK: usize = 2048;

/// Chunks of an ascending index list, and the part of the indexed arrays
/// each may write.
pub(crate) struct AscendingChunks {
    /// (the chunk's positions in the list, the first array index it may write)
    chunks: Vec<(Range<usize>, usize)>,
}

impl AscendingChunks {
    /// Chunks of `indices` (strictly ascending, each below the arrays' length).
    pub fn new(indices: &[u32]) -> Self {
        debug_assert!(indices.windows(2).all(|w| w[0] < w[1]), "not ascending");
        let chunks = (0..indices.len().div_ceil(CHUNK))
            .map(|c| {
                let list = c * CHUNK..((c + 1) * CHUNK).min(indices.len());
                let first = indices[list.start] as usize;
                (list, first)
            })
            .collect();
        Self { chunks }
    }

    /// `data` cut at the chunks' first indices: part k is
    /// `data[first_k..first_{k+1}]` (the last to the end); what lies before
    /// the first chunk's first index is no part.
    pub fn split<'a, T>(&self, data: &'a mut [T]) -> Vec<&'a mut [T]> {
        let mut parts = Vec::with_capacity(self.chunks.len());
        let Some(&(_, first)) = self.chunks.first() else {
            return parts;
        };
        let mut rest = &mut data[first..];
        for (k, &(_, start)) in self.chunks.iter().enumerate() {
            let end = self.chunks.get(k + 1).map_or(start + rest.len(), |c| c.1);
            let (part, tail) = rest.split_at_mut(end - start);
            parts.push(part);
            rest = tail;
        }
        parts
    }

    /// Each chunk's positions in the list and its first index: index i of
    /// the chunk is element i - first of its part from [`Self::split`].
    pub fn ranges(&self) -> impl IndexedParallelIterator<Item = (Range<usize>, usize)> + '_ {
        self.chunks.par_iter().cloned()
    }
}

/// Sets `a[i] = f(i, a[i])` for every i of `indices` (strictly ascending), in
/// parallel; every other element is left as it is.
pub(crate) fn update_at<A: Send + Copy>(
    indices: &[u32],
    a: &mut [A],
    f: impl Fn(usize, A) -> A + Sync,
) {
    let chunks = AscendingChunks::new(indices);
    chunks
        .ranges()
        .zip(chunks.split(a))
        .for_each(|((list, offset), a)| {
            for &i in &indices[list] {
                let i = i as usize;
                a[i - offset] = f(i, a[i - offset]);
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every listed element is written once, with its own index, and no
    /// other, for lists shorter and longer than a chunk.
    #[test]
    fn writes_each_listed_element_and_no_other() {
        for n in [0usize, 1, 5, CHUNK - 1, CHUNK, CHUNK + 1, 5 * CHUNK + 17] {
            let indices: Vec<u32> = (0..n as u32).map(|k| 3 * k + 1 + k % 2).collect();
            let len = indices.last().map_or(4, |&i| i as usize + 3);
            let mut a = vec![-1i64; len];
            update_at(&indices, &mut a, |i, _| i as i64);
            update_at(&indices, &mut a, |i, x| x + i as i64);
            for (i, &x) in a.iter().enumerate() {
                let listed = indices.binary_search(&(i as u32)).is_ok();
                let expected = if listed { 2 * i as i64 } else { -1 };
                assert_eq!(x, expected, "n = {n}, element {i}");
            }
        }
    }
}
