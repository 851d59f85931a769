//! One particle's neighbours within the support, gathered from its
//! candidates into a fixed-size batch, so that the pair terms can be
//! evaluated [`LANES`] pairs at a time (SIMD) instead of one pair after
//! another.
//!
//! Candidates are found per cell, not per particle: the particles of a cell
//! share their 3x3x3 block of 2h cells, and of the block only the particles
//! within the support of the cell's bounding box can be anyone's neighbour
//! (at most about three quarters of it: a cell grown by the support on every
//! side is 20.6 of the block's 27 cell volumes). [`Candidates`] holds those, once per cell,
//! as contiguous x, y, z arrays.
//!
//! Why a batch: the candidates are still about five times as many as the
//! neighbours, so the support test must not branch (a branch taken one time
//! in five is mispredicted often), and the pair terms (a square root, two
//! divisions, the kernel) are one long chain of dependent operations per
//! pair that only independent pairs side by side can hide. So the test
//! writes every candidate's number at the end of the batch and moves the end
//! on only when the candidate is inside the support; the evaluation then
//! gathers the neighbours' r_ab and fields into contiguous arrays and runs
//! over them [`LANES`] at a time ([`crate::simd::F64x4`]), with no branch
//! and one running sum per lane.
//!
//! The evaluation sees the batch padded to a whole number of lanes with
//! entries whose every pair term is exactly zero ([`NeighbourBatch::gather`]).
//! They are not counted as interactions.

use crate::neighbour_grid::CellRanges;
use crate::particles::Vec3;
use crate::simd::{F64x4, LANES, Real};
use nalgebra::Vector3;

/// Entries of one batch, a multiple of [`LANES`].
pub const CAPACITY: usize = 256;

/// The neighbours found so far (their numbers among the cell's
/// [`Candidates`]), and the arrays the evaluation gathers their r_ab,
/// |r_ab|^2 and fields into.
pub struct NeighbourBatch {
    pub index: [u32; CAPACITY],
    pub rx: [f64; CAPACITY],
    pub ry: [f64; CAPACITY],
    pub rz: [f64; CAPACITY],
    pub r2: [f64; CAPACITY],
    pub vx: [f64; CAPACITY],
    pub vy: [f64; CAPACITY],
    pub vz: [f64; CAPACITY],
    pub rho: [f64; CAPACITY],
    pub mass: [f64; CAPACITY],
    pub p_over_rho2: [f64; CAPACITY],
}

impl NeighbourBatch {
    /// A batch on the heap (about 21 KiB), made once per worker and reused.
    pub fn boxed() -> Box<Self> {
        let zeros = [0.0; CAPACITY];
        Box::new(Self {
            index: [0; CAPACITY],
            rx: zeros,
            ry: zeros,
            rz: zeros,
            r2: zeros,
            vx: zeros,
            vy: zeros,
            vz: zeros,
            rho: zeros,
            mass: zeros,
            p_over_rho2: zeros,
        })
    }

    /// Gathers entry k's r_ab = `pos_a - r_b` of candidate `index[k]` of
    /// `candidates`, its |r_ab|^2, and (through `fields(batch, k, j)`, with
    /// j the neighbour's index in its set) the neighbour's own fields, for k
    /// in `0..len`; then pads the arrays to a whole number of lanes with
    /// entries whose every pair term is zero (r_ab = 0, |r_ab|^2 = 0, v = 0,
    /// m = 0, P/rho^2 = 0, rho = 1 so that nothing divides by zero). Returns
    /// the padded length.
    #[inline(always)]
    pub fn gather(
        &mut self,
        len: usize,
        pos_a: &Vec3,
        candidates: &Candidates,
        mut fields: impl FnMut(&mut Self, usize, usize),
    ) -> usize {
        let len = len.min(CAPACITY);
        let c = candidates;
        for k in 0..len {
            let i = self.index[k] as usize;
            let rab = pos_a - Vec3::new(c.x[i], c.y[i], c.z[i]);
            (self.rx[k], self.ry[k], self.rz[k]) = (rab.x, rab.y, rab.z);
            self.r2[k] = rab.norm_squared();
            fields(self, k, c.index[i] as usize);
        }
        let padded = len.div_ceil(LANES) * LANES;
        for k in len..padded {
            for a in [
                &mut self.rx,
                &mut self.ry,
                &mut self.rz,
                &mut self.r2,
                &mut self.vx,
                &mut self.vy,
                &mut self.vz,
                &mut self.mass,
                &mut self.p_over_rho2,
            ] {
                a[k] = 0.0;
            }
            self.rho[k] = 1.0;
        }
        padded
    }

    /// r_ab and |r_ab|^2 of entries `c..c + LANES`.
    #[inline(always)]
    pub fn separation(&self, c: usize) -> (Vector3<F64x4>, F64x4) {
        let rab = Vector3::new(
            F64x4::load(&self.rx, c),
            F64x4::load(&self.ry, c),
            F64x4::load(&self.rz, c),
        );
        (rab, F64x4::load(&self.r2, c))
    }

    /// The velocities of entries `c..c + LANES`.
    #[inline(always)]
    pub fn velocity(&self, c: usize) -> Vector3<F64x4> {
        Vector3::new(
            F64x4::load(&self.vx, c),
            F64x4::load(&self.vy, c),
            F64x4::load(&self.vz, c),
        )
    }
}

/// For each 4-bit mask of the candidates of a lane group inside the
/// support, the lanes that are, first (the rest is never read).
const KEPT_LANES: [[u32; LANES]; 1 << LANES] = {
    let mut table = [[0; LANES]; 1 << LANES];
    let mut mask = 0;
    while mask < 1 << LANES {
        let (mut kept, mut lane) = (0, 0);
        while lane < LANES {
            if mask >> lane & 1 == 1 {
                table[mask][kept] = lane as u32;
                kept += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

/// The candidates of one cell's particles: the particles of the other set
/// in the cell's 3x3x3 block that lie within the support of the box around
/// the cell's particles (no particle outside it is closer than the support
/// to any of them), in block order, as their indices and x, y, z arrays.
/// Each array has `LANES - 1` entries more (at infinity), so that a lane
/// group starting at any candidate can be read.
#[derive(Clone, Debug, Default)]
pub struct Candidates {
    /// Entries `0..len` of these are the candidates; the arrays are longer
    /// (kept from cell to cell, so that collecting allocates nothing).
    pub index: Vec<u32>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    len: usize,
}

impl Candidates {
    /// The number of candidates.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Replaces these with the particles of `pos_b` in `ranges` within the
    /// support of the box [`lo`, `hi`] (squared distance below `support2`).
    /// Like the support test, without a branch on the distance: every
    /// particle is written at the end, which moves on only if it is kept.
    ///
    /// Exact, not approximate: the distance to the box is computed with
    /// the same subtractions, squares and sums as the distance to any
    /// particle a in it, each of which is monotone in its arguments, so it
    /// is never larger than that computed |r_ab|^2.
    pub fn collect(
        &mut self,
        ranges: &CellRanges,
        pos_b: &[Vec3],
        (lo, hi): (Vec3, Vec3),
        support2: f64,
    ) {
        let most = ranges.iter().map(|r| r.len()).sum::<usize>() + LANES;
        if self.index.len() < most {
            self.index.resize(most, 0);
            for c in [&mut self.x, &mut self.y, &mut self.z] {
                c.resize(most, 0.0);
            }
        }
        let outside = |p: f64, lo: f64, hi: f64| (lo - p).max(p - hi).max(0.0);
        let mut len = 0;
        for range in ranges.iter() {
            for (j, p) in range.clone().zip(&pos_b[range.clone()]) {
                let d = Vec3::new(
                    outside(p.x, lo.x, hi.x),
                    outside(p.y, lo.y, hi.y),
                    outside(p.z, lo.z, hi.z),
                );
                self.index[len] = j as u32;
                (self.x[len], self.y[len], self.z[len]) = (p.x, p.y, p.z);
                len += usize::from(d.norm_squared() < support2);
            }
        }
        for c in [&mut self.x, &mut self.y, &mut self.z] {
            c[len..len + LANES - 1].fill(f64::INFINITY);
        }
        self.len = len;
    }
}

/// A worker's scratch for a batched pair loop over the particles of one
/// set: its batch, and the candidates in `N` other sets (or the same) of the
/// cell it is in. The particles of a cell come one after the other, so the
/// candidates are collected once per cell ([`Scratch::enter`]).
pub struct Scratch<const N: usize> {
    pub batch: Box<NeighbourBatch>,
    pub candidates: [Candidates; N],
    /// The cell `candidates` are of.
    cell: usize,
}

impl<const N: usize> Scratch<N> {
    pub fn new() -> Self {
        Self {
            batch: NeighbourBatch::boxed(),
            candidates: std::array::from_fn(|_| Candidates::default()),
            cell: usize::MAX,
        }
    }

    /// Makes `candidates[s]` those of `blocks[s]` (a block's ranges and the
    /// positions they index) for the cell numbered `cell`, whose own
    /// particles are at `own`, unless they already are.
    #[inline(always)]
    pub fn enter(
        &mut self,
        cell: usize,
        own: impl FnOnce() -> (Vec3, Vec3),
        blocks: [(&CellRanges, &[Vec3]); N],
        support2: f64,
    ) {
        if self.cell == cell {
            return;
        }
        let cell_box = own();
        for (candidates, (ranges, pos)) in self.candidates.iter_mut().zip(blocks) {
            candidates.collect(ranges, pos, cell_box, support2);
        }
        self.cell = cell;
    }
}

impl<const N: usize> Default for Scratch<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// The box around `pos` (its smallest and largest coordinates).
pub fn bounding_box(pos: &[Vec3]) -> (Vec3, Vec3) {
    let inf = Vec3::repeat(f64::INFINITY);
    pos.iter()
        .fold((inf, -inf), |(lo, hi), p| (lo.inf(p), hi.sup(p)))
}

/// Collects the numbers (in `candidates`) of the candidates closer to
/// `pos_a` than the support (r2 < `support2`) into `batch.index`, and calls
/// `evaluate(batch, len)` when it is nearly full and once at the end, with
/// entries `0..len` found. Returns the number of neighbours found. A
/// particle of the same set finds itself (r2 = 0); its pair terms are zero.
///
/// The candidates are tested [`LANES`] at a time: their squared distances
/// from the x, y, z arrays in one vector operation each, the four answers as
/// one mask, and the numbers of those inside written at once from a table
/// (`KEPT_LANES`), the end of the batch moving on by their number. No
/// branch depends on a distance, and only numbers are written: the
/// evaluation recomputes r_ab of the few that are inside
/// ([`NeighbourBatch::gather`], the same arithmetic, so the same bits). The
/// last group may read past the last candidate (into the padding); those
/// lanes are masked off.
#[inline(always)]
pub fn for_each_batch(
    pos_a: &Vec3,
    candidates: &Candidates,
    support2: f64,
    batch: &mut NeighbourBatch,
    mut evaluate: impl FnMut(&mut NeighbourBatch, usize),
) -> u64 {
    let mut len = 0usize;
    let mut found = 0u64;
    let (xa, ya, za) = (
        F64x4::splat(pos_a.x),
        F64x4::splat(pos_a.y),
        F64x4::splat(pos_a.z),
    );
    let (x, y, z) = (&candidates.x, &candidates.y, &candidates.z);
    let n = candidates.len();
    for start in (0..n).step_by(LANES) {
        if len > CAPACITY - LANES {
            evaluate(batch, len);
            found += len as u64;
            len = 0;
        }
        let (dx, dy, dz) = (
            xa - F64x4::load(x, start),
            ya - F64x4::load(y, start),
            za - F64x4::load(z, start),
        );
        let r2 = dx * dx + dy * dy + dz * dz;
        let in_range = (1usize << (n - start).min(LANES)) - 1;
        let mask = r2.lt_mask(support2) & in_range;
        let lanes = KEPT_LANES[mask];
        let slots: &mut [u32; LANES] = (&mut batch.index[len..len + LANES])
            .try_into()
            .expect("room for a lane group");
        for l in 0..LANES {
            slots[l] = start as u32 + lanes[l];
        }
        len += mask.count_ones() as usize;
    }
    if len > 0 {
        evaluate(batch, len);
        found += len as u64;
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbour_grid::tests::pseudo_random_points;
    use crate::neighbour_grid::{CellLattice, cell_of_particle, for_each_neighbour, sort_by_cell};

    /// The batches hold exactly the neighbours `for_each_neighbour` visits,
    /// in the same order, with their r_ab and r^2 bit for bit, and padding
    /// that is zero.
    #[test]
    fn batches_hold_exactly_the_neighbours_and_zero_padding() {
        // Dense enough that some particles have more than one batch of neighbours.
        let pts = pseudo_random_points(20000, 99, Vec3::new(0.6, 0.6, 0.6));
        let support = 0.1;
        let lattice = CellLattice::new(Vec3::zeros(), Vec3::new(0.6, 0.6, 0.6), support);
        let (order, cells) = sort_by_cell(&lattice, &pts);
        let sorted: Vec<Vec3> = order.iter().map(|&i| pts[i as usize]).collect();
        let cell_of = cell_of_particle(&cells);
        let mut batch = NeighbourBatch::boxed();
        let mut candidates = Candidates::default();
        let (mut most, mut pruned) = (0, 0);
        let s2 = support * support;
        for a in (0..sorted.len()).step_by(13) {
            let cell = cell_of[a] as usize;
            let ranges = cells.block(&lattice, cells.coords(&lattice, cell));
            let cell_box = bounding_box(&sorted[cells.particles(cell)]);
            candidates.collect(&ranges, &sorted, cell_box, s2);
            pruned += ranges.iter().map(|r| r.len()).sum::<usize>() - candidates.len();
            let mut expected = Vec::new();
            for_each_neighbour(&ranges, &sorted[a], &sorted, s2, |j, rab, r2| {
                expected.push((j as u32, rab, r2));
            });
            let mut got = Vec::new();
            let found = for_each_batch(&sorted[a], &candidates, s2, &mut batch, |b, len| {
                let padded = b.gather(len, &sorted[a], &candidates, |b, k, j| b.mass[k] = j as f64);
                assert_eq!(padded % LANES, 0);
                assert!(padded < len + LANES);
                for k in 0..padded {
                    let rab = Vec3::new(b.rx[k], b.ry[k], b.rz[k]);
                    if k >= len {
                        let padding = (rab, b.r2[k], b.mass[k], b.rho[k]);
                        assert_eq!(padding, (Vec3::zeros(), 0.0, 0.0, 1.0));
                    } else {
                        got.push((b.mass[k] as u32, rab, b.r2[k]));
                    }
                }
            });
            assert_eq!(found as usize, expected.len());
            assert_eq!(got, expected, "particle {a}");
            most = most.max(found);
        }
        assert!(most > CAPACITY as u64, "no particle filled a batch: {most}");
        assert!(pruned > 0, "the cell box pruned nothing");
    }
}
