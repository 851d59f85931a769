//! One particle's neighbours within the support, found among its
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
//! takes the neighbours [`LANES`] at a time ([`NeighbourBatch::for_each_group`]):
//! each field of the four is loaded straight into one vector
//! ([`crate::simd::F64x4`], [`lanes_of`]), and the terms run with no branch
//! and one running sum per lane.
//!
//! In the last group of a batch, the lanes past the end read some other
//! candidate (a real particle, so every term is finite) and a lane mask
//! zeroes their mass, and so every one of their pair terms. They are not
//! counted as interactions.
//!
//! (Loading each field of four neighbours into a vector replaced copying
//! them, one scalar at a time, into contiguous arrays for the evaluation:
//! ten stores per pair, and this CPU does one store per cycle. Same
//! numbers, bit for bit; README, Performance.)

use crate::interaction::SetView;
use crate::neighbour_grid::RangeList;
use crate::particles::Vec3;
use crate::predicted_state::{Densities, Vec3f};
use crate::simd::{F64x4, LANES, Real};
use nalgebra::Vector3;

/// Entries of one batch, a multiple of [`LANES`].
pub const CAPACITY: usize = 256;

/// The neighbours found so far: their numbers among the cell's
/// [`Candidates`].
pub struct NeighbourBatch {
    pub index: [u32; CAPACITY],
}

/// One lane group of a batch's neighbours: their indices in their set, a
/// lane mask (1 for a neighbour; 0 for a lane past the end, which reads
/// some other candidate, a real particle, whose terms the mask zeroes
/// through its mass), r_ab and |r_ab|^2.
pub struct LaneGroup {
    pub j: [usize; LANES],
    pub present: F64x4,
    /// The number of neighbours in the group (its first lanes).
    pub valid: usize,
    pub rab: Vector3<F64x4>,
    pub r2: F64x4,
}

impl NeighbourBatch {
    /// A batch on the heap, made once per worker and reused.
    pub fn boxed() -> Box<Self> {
        Box::new(Self {
            index: [0; CAPACITY],
        })
    }

    /// Lane group `k..k + LANES` of the `len` entries found among
    /// `candidates`, seen from particle a at `pa` (in every lane). Its r_ab
    /// are the arithmetic of the support test ([`for_each_batch`]) on the
    /// same numbers, so the same bits. The caller multiplies the
    /// neighbours' masses by `present`, which makes every pair term of a
    /// lane past the end zero.
    #[inline(always)]
    fn group(
        &self,
        k: usize,
        len: usize,
        candidates: &CandidateArrays<'_>,
        pa: &Vector3<F64x4>,
    ) -> LaneGroup {
        let c = candidates;
        // Entries past the end hold whatever an earlier group left there:
        // clamped (a no-op for the others), they are some candidate, a real
        // particle, and masked off.
        let found: &[u32; LANES] = self.index[k..k + LANES].try_into().expect("a lane group");
        let entry = found.map(|e| (e as usize).min(c.last));
        let pb = Vector3::new(
            F64x4(entry.map(|e| c.x[e])),
            F64x4(entry.map(|e| c.y[e])),
            F64x4(entry.map(|e| c.z[e])),
        );
        let rab = pa - pb;
        let valid = (len - k).min(LANES);
        LaneGroup {
            j: entry.map(|e| c.index[e] as usize),
            present: PRESENT[valid],
            valid,
            r2: rab.dot(&rab),
            rab,
        }
    }
}

impl NeighbourBatch {
    /// Calls `evaluate(fields, group)` for each lane group of the `len`
    /// entries found among `candidates` (neighbours of particle a at `pa`,
    /// in every lane), in order, with the neighbours' indices `group.j`
    /// clamped to `set` (`Fields::clamp`) so that loading their fields
    /// needs no bounds checks. Nothing is called when either is empty.
    #[inline(always)]
    pub fn for_each_group<'a>(
        &self,
        len: usize,
        candidates: &Candidates,
        set: &SetView<'a>,
        pa: &Vector3<F64x4>,
        mut evaluate: impl FnMut(&Fields<'a>, LaneGroup),
    ) {
        let (Some(fields), Some(candidates)) = (Fields::new(set), candidates.arrays()) else {
            return;
        };
        for k in (0..len).step_by(LANES) {
            let mut group = self.group(k, len, &candidates, pa);
            group.j = fields.clamp(group.j);
            evaluate(&fields, group);
        }
    }
}

/// A cell's candidates cut to their number: an entry clamped to the last
/// (a no-op for an entry found) needs no bounds check per array and lane.
struct CandidateArrays<'a> {
    x: &'a [f64],
    y: &'a [f64],
    z: &'a [f64],
    index: &'a [u32],
    last: usize,
}

impl Candidates {
    /// The arrays of the candidates, if there are any.
    #[inline(always)]
    fn arrays(&self) -> Option<CandidateArrays<'_>> {
        let n = self.len;
        Some(CandidateArrays {
            x: &self.x[..n],
            y: &self.y[..n],
            z: &self.z[..n],
            index: &self.index[..n],
            last: n.checked_sub(1)?,
        })
    }
}

/// A set's fields the pair terms read, cut to one length, so that an index
/// clamped to it once (`Fields::clamp`, a no-op for a real index) needs no
/// bounds check per field. Walls have no velocity (`vel` is empty).
pub struct Fields<'a> {
    pub vel: &'a [Vec3f],
    pub mass: &'a [f32],
    /// Densities and P / rho^2.
    pub density: Densities<'a>,
    last: usize,
}

impl<'a> Fields<'a> {
    /// The fields of `set`, if it has any particle.
    #[inline(always)]
    fn new(set: &SetView<'a>) -> Option<Self> {
        let n = set.mass.len();
        let vel = if set.vel.is_empty() {
            set.vel
        } else {
            &set.vel[..n]
        };
        Some(Self {
            vel,
            mass: &set.mass[..n],
            density: set.density.cut(n),
            last: n.checked_sub(1)?,
        })
    }

    /// The indices `j`, each at most the last particle's.
    #[inline(always)]
    fn clamp(&self, j: [usize; LANES]) -> [usize; LANES] {
        j.map(|j| j.min(self.last))
    }
}

/// One value (f64, or f32 read as f64) of each of four particles:
/// `values[j[l]]` in lane l.
#[inline(always)]
pub fn lanes_of<T: Copy + Into<f64>>(values: &[T], j: [usize; LANES]) -> F64x4 {
    F64x4(j.map(|j| values[j].into()))
}

/// One stored velocity of each of four particles, as a vector of lanes.
#[inline(always)]
pub fn lanes_of3(values: &[Vec3f], j: [usize; LANES]) -> Vector3<F64x4> {
    let v = j.map(|j| &values[j]);
    Vector3::new(
        F64x4(v.map(|v| v.x as f64)),
        F64x4(v.map(|v| v.y as f64)),
        F64x4(v.map(|v| v.z as f64)),
    )
}

/// The lane mask of a group with `m` entries found: 1 in its first `m` lanes.
const PRESENT: [F64x4; LANES + 1] = {
    let mut table = [F64x4([0.0; LANES]); LANES + 1];
    let mut m = 0;
    while m <= LANES {
        let mut lane = 0;
        while lane < m {
            table[m].0[lane] = 1.0;
            lane += 1;
        }
        m += 1;
    }
    table
};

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
        ranges: RangeList<'_>,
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
        // max as a comparison (one instruction; f64::max also handles NaN).
        let max = |a: f64, b: f64| if a > b { a } else { b };
        let outside = |p: f64, lo: f64, hi: f64| max(max(lo - p, p - hi), 0.0);
        // The arrays cut to `most` and the end clamped to the last entry (a
        // no-op: the end never passes the particles visited) need no bounds
        // check per write.
        let last = most - 1;
        let (index, x, y, z) = (
            &mut self.index[..most],
            &mut self.x[..most],
            &mut self.y[..most],
            &mut self.z[..most],
        );
        let mut len = 0;
        for range in ranges.iter() {
            for (j, p) in range.clone().zip(&pos_b[range.clone()]) {
                let d = Vec3::new(
                    outside(p.x, lo.x, hi.x),
                    outside(p.y, lo.y, hi.y),
                    outside(p.z, lo.z, hi.z),
                );
                let at = len.min(last);
                index[at] = j as u32;
                (x[at], y[at], z[at]) = (p.x, p.y, p.z);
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
        blocks: [(RangeList<'_>, &[Vec3]); N],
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

/// Collects the numbers (in `candidates`) of the candidates from entry
/// `from` on that are closer to `pos_a` than the support (r2 < `support2`)
/// into `batch.index`, and calls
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
/// ([`NeighbourBatch::for_each_group`], the same arithmetic, so the same bits). The
/// last group may read past the last candidate, into the padding at
/// infinity, which is never inside the support.
#[inline(always)]
pub fn for_each_batch(
    pos_a: &Vec3,
    candidates: &Candidates,
    from: usize,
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
    // Whole lane groups: the arrays have room for the last one (see
    // [`Candidates`]), and cut to it, each group needs no bounds check.
    let groups = from..from + candidates.len().saturating_sub(from).div_ceil(LANES) * LANES;
    let (x, y, z) = (
        candidates.x[groups.clone()].chunks_exact(LANES),
        candidates.y[groups.clone()].chunks_exact(LANES),
        candidates.z[groups].chunks_exact(LANES),
    );
    for (g, ((x, y), z)) in x.zip(y).zip(z).enumerate() {
        let start = from + g * LANES;
        if len > CAPACITY - LANES {
            evaluate(batch, len);
            found += len as u64;
            len = 0;
        }
        let (dx, dy, dz) = (
            xa - F64x4::from_slice(x),
            ya - F64x4::from_slice(y),
            za - F64x4::from_slice(z),
        );
        // Past the last candidate the arrays are at infinity: r2 = inf, out.
        let r2 = dx * dx + dy * dy + dz * dz;
        let mask = r2.lt_mask(support2);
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
    use crate::simd::splat3;

    /// The batches hold exactly the neighbours `for_each_neighbour` visits,
    /// in the same order, and lanes past the end are masked off.
    #[test]
    fn batches_hold_exactly_the_neighbours_and_mask_the_rest() {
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
            candidates.collect(ranges.list(), &sorted, cell_box, s2);
            pruned += ranges.iter().map(|r| r.len()).sum::<usize>() - candidates.len();
            let mut expected = Vec::new();
            for_each_neighbour(ranges.list(), &sorted[a], &sorted, s2, |j, rab, r2| {
                expected.push((j as u32, rab, r2));
            });
            let mut got = Vec::new();
            let found = for_each_batch(&sorted[a], &candidates, 0, s2, &mut batch, |b, len| {
                for k in (0..len).step_by(LANES) {
                    let arrays = candidates.arrays().expect("candidates");
                    let g = b.group(k, len, &arrays, &splat3(&sorted[a]));
                    for l in 0..LANES {
                        let (j, rab) =
                            (g.j[l], Vec3::new(g.rab.x.0[l], g.rab.y.0[l], g.rab.z.0[l]));
                        if k + l < len {
                            assert_eq!(g.present.0[l], 1.0);
                            assert_eq!(g.r2.0[l], rab.norm_squared());
                            got.push((j as u32, rab, g.r2.0[l]));
                        } else {
                            assert_eq!(g.present.0[l], 0.0, "past the end");
                            assert!(candidates.index[..candidates.len()].contains(&(j as u32)));
                        }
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
