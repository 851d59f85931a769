//! One particle's neighbours within the support, gathered from its candidate
//! cell ranges into a fixed-size batch, so that the pair terms can be
//! evaluated [`LANES`] pairs at a time (SIMD) instead of one pair after
//! another.
//!
//! Why a batch: a 3x3x3 block of 2h cells holds about six times as many
//! candidates as the support does neighbours, so the support test must not
//! branch (a branch taken one time in six is mispredicted often), and the
//! pair terms (a square root, two divisions, the kernel) are one long chain
//! of dependent operations per pair that only independent pairs side by side
//! can hide. So the test writes every candidate's index at the end of the
//! batch and moves the end on only when the candidate is inside the support;
//! the evaluation then gathers the neighbours' r_ab and fields into
//! contiguous arrays and runs over them [`LANES`] at a time
//! ([`crate::simd::F64x4`]), with no branch and one running sum per lane.
//!
//! The evaluation sees the batch padded to a whole number of lanes with
//! entries whose every pair term is exactly zero ([`NeighbourBatch::gather`]).
//! They are not counted as interactions.

use crate::neighbour_grid::CellRanges;
use crate::particles::{Coordinates, Vec3};
use crate::simd::{F64x4, LANES, Real};

/// Entries of one batch, a multiple of [`LANES`].
pub const CAPACITY: usize = 256;

/// The neighbours found so far (their indices into the other set), and the
/// arrays the evaluation gathers their r_ab, |r_ab|^2 and fields into.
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

    /// Gathers entry k's r_ab = `pos_a - pos_b[index[k]]`, its |r_ab|^2, and
    /// (through `fields`) the neighbour's own fields, for k in `0..len`;
    /// then pads the arrays to a whole number of lanes with entries whose
    /// every pair term is zero (r_ab = 0, |r_ab|^2 = 0, v = 0, m = 0,
    /// P/rho^2 = 0, rho = 1 so that nothing divides by zero). Returns the
    /// padded length.
    #[inline(always)]
    pub fn gather(
        &mut self,
        len: usize,
        pos_a: &Vec3,
        pos_b: &[Vec3],
        mut fields: impl FnMut(&mut Self, usize, usize),
    ) -> usize {
        let len = len.min(CAPACITY);
        for k in 0..len {
            let j = self.index[k] as usize;
            let rab = pos_a - pos_b[j];
            (self.rx[k], self.ry[k], self.rz[k]) = (rab.x, rab.y, rab.z);
            self.r2[k] = rab.norm_squared();
            fields(self, k, j);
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

/// Collects the indices of the particles of `coords_b` in `ranges` closer to
/// `pos_a` than the support (r2 < `support2`) into `batch.index`, and calls
/// `evaluate(batch, len)` when it is nearly full and once at the end, with
/// entries `0..len` found. Returns the number of neighbours found. A
/// particle of the same set finds itself (r2 = 0); its pair terms are zero.
///
/// The candidates are tested [`LANES`] at a time: their squared distances
/// from the x, y, z arrays in one vector operation each, the four answers as
/// one mask, and the indices of those inside written at once from a table
/// (`KEPT_LANES`), the end of the batch moving on by their number. No
/// branch depends on a distance, and only indices are written: a candidate
/// is six times as likely to lie outside the support as inside, and the
/// evaluation recomputes r_ab of the few that are inside
/// ([`NeighbourBatch::gather`], the same arithmetic, so the same bits). A
/// range's last group may read past its end (`Coordinates` has room for
/// that); those lanes are masked off.
#[inline(always)]
pub fn for_each_batch(
    ranges: &CellRanges,
    pos_a: &Vec3,
    coords_b: &Coordinates,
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
    let (x, y, z) = (&coords_b.x, &coords_b.y, &coords_b.z);
    for range in ranges.iter() {
        for start in range.clone().step_by(LANES) {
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
            let in_range = (1usize << (range.end - start).min(LANES)) - 1;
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
        let coords = Coordinates::of(&sorted);
        let mut batch = NeighbourBatch::boxed();
        let mut most = 0;
        for a in (0..sorted.len()).step_by(13) {
            let ranges = cells.block(&lattice, cells.coords(&lattice, cell_of[a] as usize));
            let mut expected = Vec::new();
            for_each_neighbour(
                &ranges,
                &sorted[a],
                &sorted,
                support * support,
                |j, rab, r2| {
                    expected.push((j as u32, rab, r2));
                },
            );
            let mut got = Vec::new();
            let found = for_each_batch(
                &ranges,
                &sorted[a],
                &coords,
                support * support,
                &mut batch,
                |b, len| {
                    let padded = b.gather(len, &sorted[a], &sorted, |b, k, j| b.mass[k] = j as f64);
                    assert_eq!(padded % LANES, 0);
                    assert!(padded < len + LANES);
                    for k in 0..padded {
                        let rab = Vec3::new(b.rx[k], b.ry[k], b.rz[k]);
                        if k >= len {
                            assert_eq!(
                                (rab, b.r2[k], b.mass[k], b.rho[k]),
                                (Vec3::zeros(), 0.0, 0.0, 1.0)
                            );
                        } else {
                            assert_eq!(b.mass[k], b.index[k] as f64);
                            got.push((b.index[k], rab, b.r2[k]));
                        }
                    }
                },
            );
            assert_eq!(found as usize, expected.len());
            assert_eq!(got, expected, "particle {a}");
            most = most.max(found);
        }
        assert!(most > CAPACITY as u64, "no particle filled a batch: {most}");
    }
}
