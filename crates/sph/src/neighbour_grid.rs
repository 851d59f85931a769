//! Uniform cell grid for neighbour search, rebuilt every step.
//!
//! Cells have the kernel support (2h) as their edge, so every neighbour of a
//! particle lies in the 3x3x3 block of cells around it. The lattice of cells
//! spans the whole domain, but only occupied cells are stored: particles are
//! sorted by cell key `(ix * ny + iy) * nz + iz`, and the occupied keys are kept
//! in ascending order. The three cells of one (ix, iy) column are consecutive
//! keys, so a 3x3x3 block is nine contiguous particle ranges, found by one
//! binary search per x and short gallops from there. The fluid's own pairs
//! are each wanted once, so a fluid cell also gets the forward half of its
//! block ([`OccupiedCells::forward_block`]), and the x that hold fluid cells
//! (layers, each contiguous in key order, [`OccupiedCells::layers`]) are
//! listed for the fluid pass to cut into bands. Nothing here depends on
//! thread scheduling: the sort key is unique (cell, original index), so the
//! same input gives the same order.

use crate::awake_pool;
use crate::particles::Vec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// The lattice of cells covering the domain.
#[derive(Clone, Copy, Debug)]
pub struct CellLattice {
    origin: Vec3,
    inv_cell: f64,
    dims: [u64; 3],
}

impl CellLattice {
    /// Cells of edge `cell` covering the box [min, max].
    pub fn new(min: Vec3, max: Vec3, cell: f64) -> Self {
        let extent = max - min;
        let dim = |e: f64| ((e / cell).ceil() as u64).max(1);
        Self {
            origin: min,
            inv_cell: 1.0 / cell,
            dims: [dim(extent.x), dim(extent.y), dim(extent.z)],
        }
    }

    /// The number of cells along x, y and z.
    pub fn dims(&self) -> [u64; 3] {
        self.dims
    }

    /// Cell coordinates of a point, clamped into the lattice.
    #[inline]
    pub fn coords(&self, p: &Vec3) -> [u64; 3] {
        let c =
            |v: f64, o: f64, n: u64| (((v - o) * self.inv_cell).floor().max(0.0) as u64).min(n - 1);
        [
            c(p.x, self.origin.x, self.dims[0]),
            c(p.y, self.origin.y, self.dims[1]),
            c(p.z, self.origin.z, self.dims[2]),
        ]
    }

    #[inline]
    pub fn key(&self, c: [u64; 3]) -> u64 {
        (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]
    }

    #[inline]
    fn coords_of_key(&self, key: u64) -> [u64; 3] {
        let z = key % self.dims[2];
        let xy = key / self.dims[2];
        [xy / self.dims[1], xy % self.dims[1], z]
    }
}

/// Up to `N` contiguous ranges of indices: the particles of one set in the
/// 3x3x3 block of cells around a cell (nine columns), or the occupied cells
/// they are in, or the forward half of a block ([`ForwardRanges`]).
#[derive(Clone, Copy, Debug)]
pub struct CellRanges<const N: usize = 9> {
    len: u8,
    ranges: [(u32, u32); N],
}

/// The forward half of a block ([`OccupiedCells::forward_block`]): five
/// ranges at most, 44 bytes per fluid cell instead of a whole block's 76.
pub type ForwardRanges = CellRanges<5>;

impl<const N: usize> Default for CellRanges<N> {
    fn default() -> Self {
        Self {
            len: 0,
            ranges: [(0, 0); N],
        }
    }
}

impl<const N: usize> CellRanges<N> {
    #[inline]
    pub fn iter(&self) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
        self.list().iter()
    }

    /// The ranges, borrowed, whatever the capacity.
    #[inline]
    pub fn list(&self) -> RangeList<'_> {
        RangeList(&self.ranges[..self.len as usize])
    }

    #[inline]
    fn push(&mut self, start: u32, end: u32) {
        self.ranges[self.len as usize] = (start, end);
        self.len += 1;
    }
}

/// Contiguous ranges of indices, borrowed from a [`CellRanges`] of any capacity.
#[derive(Clone, Copy, Debug)]
pub struct RangeList<'a>(&'a [(u32, u32)]);

impl<'a> RangeList<'a> {
    #[inline]
    pub fn iter(self) -> impl Iterator<Item = std::ops::Range<usize>> + 'a {
        self.0.iter().map(|&(s, e)| s as usize..e as usize)
    }
}

/// One particle set sorted by cell: occupied cells and their particle ranges.
#[derive(Clone, Debug, Default)]
pub struct OccupiedCells {
    /// Occupied cell keys, ascending.
    keys: Vec<u64>,
    /// `starts[u]..starts[u + 1]` are the particles of cell `keys[u]`.
    starts: Vec<u32>,
}

impl OccupiedCells {
    pub fn cell_count(&self) -> usize {
        self.keys.len()
    }

    /// Calls `f(u0, u1)` for each of the (up to nine) columns of the 3x3x3
    /// block around cell `c` that hold occupied cells `u0..u1`. The three
    /// cells of a column are consecutive keys, and the three columns of one
    /// x follow each other in key order, so one search per x finds the
    /// first column and short gallops from there the rest. That search
    /// starts from `from`, where the last block's searches ended (for
    /// blocks visited in key order, a few keys on): see [`BlockSearch`].
    #[inline]
    fn block_columns(
        &self,
        lattice: &CellLattice,
        c: [u64; 3],
        from: &mut BlockSearch,
        mut f: impl FnMut(usize, usize),
    ) {
        let d = lattice.dims;
        let (z0, z1) = (c[2].saturating_sub(1), (c[2] + 1).min(d[2] - 1));
        let (y0, y1) = (c[1].saturating_sub(1), (c[1] + 1).min(d[1] - 1));
        for x in c[0].saturating_sub(1)..=(c[0] + 1).min(d[0] - 1) {
            // x - 1, x, x + 1: one start each.
            let start = &mut from.0[(x + 1 - c[0]) as usize];
            let first = lattice.key([x, y0, z0]);
            let mut u = seek(&self.keys, *start, |k| k < first);
            *start = u;
            for y in y0..=y1 {
                let lo = lattice.key([x, y, z0]);
                let hi = lattice.key([x, y, z1]);
                let u0 = gallop(&self.keys, u, |k| k < lo);
                u = gallop(&self.keys, u0, |k| k <= hi);
                if u > u0 {
                    f(u0, u);
                }
            }
        }
    }

    /// The particle ranges of this set in the 3x3x3 block around cell `c`.
    pub fn block(&self, lattice: &CellLattice, c: [u64; 3]) -> CellRanges {
        self.block_with_cells(lattice, c, &mut BlockSearch::default())
            .0
    }

    /// The particle ranges of this set in the 3x3x3 block around cell `c`,
    /// and the ranges of occupied cells they are the particles of; the
    /// searches start from `from` and leave it for the next block.
    pub fn block_with_cells(
        &self,
        lattice: &CellLattice,
        c: [u64; 3],
        from: &mut BlockSearch,
    ) -> (CellRanges, CellRanges) {
        let (mut particles, mut cells) = (CellRanges::default(), CellRanges::default());
        self.block_columns(lattice, c, from, |u0, u1| {
            particles.push(self.starts[u0], self.starts[u1]);
            cells.push(u0 as u32, u1 as u32);
        });
        (particles, cells)
    }

    /// The particle ranges of this set in the *forward half* of the 3x3x3
    /// block around occupied cell `u`: the cell itself first, then the cell
    /// above it (z + 1), the column at (x, y + 1) and the three columns at
    /// x + 1. Of any two cells in each other's block, exactly one has the
    /// other in its forward half (unless they are one cell), so a pass over
    /// the forward halves meets every pair of particles once: in the cell
    /// of the one that comes first in key order. At most five ranges: the
    /// cell and the one above it are consecutive keys, so one range.
    pub fn forward_block(&self, lattice: &CellLattice, u: usize) -> ForwardRanges {
        let (d, c) = (lattice.dims, self.coords(lattice, u));
        let mut out = ForwardRanges::default();
        let mut push = |u0: usize, u1: usize| {
            if u1 > u0 {
                out.push(self.starts[u0], self.starts[u1]);
            }
        };
        let above = c[2] + 1 < d[2] && self.keys.get(u + 1) == Some(&(self.keys[u] + 1));
        push(u, u + 1 + usize::from(above));
        let (z0, z1) = (c[2].saturating_sub(1), (c[2] + 1).min(d[2] - 1));
        // Columns in ascending key order, each found by galloping on from
        // the last: (x, y + 1), then (x + 1, y - 1..=y + 1).
        let mut from = u;
        let mut column = |x: u64, y: u64, push: &mut dyn FnMut(usize, usize)| {
            let (lo, hi) = (lattice.key([x, y, z0]), lattice.key([x, y, z1]));
            let u0 = gallop(&self.keys, from, |k| k < lo);
            from = gallop(&self.keys, u0, |k| k <= hi);
            push(u0, from);
        };
        if c[1] + 1 < d[1] {
            column(c[0], c[1] + 1, &mut push);
        }
        if c[0] + 1 < d[0] {
            for y in c[1].saturating_sub(1)..=(c[1] + 1).min(d[1] - 1) {
                column(c[0] + 1, y, &mut push);
            }
        }
        out
    }

    /// The x of the lattice that hold occupied cells, ascending (each a
    /// layer of cells one cell thick, contiguous in key order).
    pub fn layers(&self, lattice: &CellLattice) -> Vec<u64> {
        let per_x = lattice.dims[1] * lattice.dims[2];
        // Deduplicated as found: a few hundred layers, not a cell each.
        let mut layers: Vec<u64> = Vec::new();
        for x in self.keys.iter().map(|&k| k / per_x) {
            if layers.last() != Some(&x) {
                layers.push(x);
            }
        }
        layers
    }

    /// The occupied cells at x whose y is in `rows` (a contiguous run: the
    /// cells of one x are in (y, z) order).
    pub fn cells_in(
        &self,
        lattice: &CellLattice,
        x: u64,
        rows: std::ops::Range<u64>,
    ) -> std::ops::Range<usize> {
        if x >= lattice.dims[0] {
            return 0..0;
        }
        let first = |y: u64| {
            let key = lattice.key([x, y.min(lattice.dims[1]), 0]);
            self.keys.partition_point(|&k| k < key)
        };
        first(rows.start)..first(rows.end)
    }

    /// The particles of occupied cells `cells`.
    pub fn particles_of(&self, cells: &std::ops::Range<usize>) -> std::ops::Range<usize> {
        self.starts[cells.start] as usize..self.starts[cells.end] as usize
    }

    /// Cell coordinates of occupied cell `u`.
    pub fn coords(&self, lattice: &CellLattice, u: usize) -> [u64; 3] {
        lattice.coords_of_key(self.keys[u])
    }

    /// The particles of occupied cell `u`.
    pub fn particles(&self, u: usize) -> std::ops::Range<usize> {
        self.starts[u] as usize..self.starts[u + 1] as usize
    }
}

/// The first index at or after `from` where `before` turns false (`keys`
/// is sorted, so `before` is true on a prefix): an exponential then a binary
/// search, in steps logarithmic in the distance moved rather than in
/// `keys.len()`.
#[inline]
fn gallop(keys: &[u64], from: usize, before: impl Fn(u64) -> bool) -> usize {
    let mut step = 1;
    let mut lo = from;
    let mut hi = from;
    while hi < keys.len() && before(keys[hi]) {
        lo = hi + 1;
        hi = from + step;
        step *= 2;
    }
    let hi = hi.min(keys.len());
    lo + keys[lo..hi].partition_point(|&k| before(k))
}

/// Where the last block's searches in a set's keys ended, one per x of the
/// block: blocks visited in key order start from there instead of
/// searching all the keys (a DEM's boundary has 10^5 and more occupied
/// cells). Any start gives the same block; a start past the answer costs
/// a search of the keys before it.
#[derive(Clone, Copy, Debug, Default)]
pub struct BlockSearch([usize; 3]);

/// The first index from which `before` is false in sorted `keys`, found
/// from `from` on (galloping) when the answer is there, else by a binary
/// search of the keys before it.
fn seek(keys: &[u64], from: usize, before: impl Fn(u64) -> bool) -> usize {
    let from = from.min(keys.len());
    if from > 0 && !before(keys[from - 1]) {
        keys[..from].partition_point(|&k| before(k))
    } else {
        gallop(keys, from, before)
    }
}

/// Below this many particles the cell sort is std's stable sort, of the two
/// halves side by side ([`sort_in_halves`]): at 10k, rayon's sort took
/// 0.043 s per 600 steps on two threads, std's 0.028 s on one (it merges
/// the runs a re-sort finds); its scratch (half the keys) stays small.
const PARALLEL_SORT_MIN: usize = 1 << 15;

/// Sorts a particle set by cell. Returns the permutation (new index i holds
/// old index `order[i]`) and the occupied cells of the sorted set.
pub fn sort_by_cell(lattice: &CellLattice, pos: &[Vec3]) -> (Vec<u32>, OccupiedCells) {
    let mut order = vec![0; pos.len()];
    let cells = sort_by_cell_in(lattice, pos, &mut vec![0; pos.len()], &mut order);
    (order, cells)
}

/// [`sort_by_cell`] into buffers the caller has free at this point, so that
/// it allocates nothing but the cells: the permutation into `order`, and
/// the sort's keys into `scratch` (both at least `pos.len()` long, their
/// contents overwritten) where the lattice's keys fit in 32 bits (any
/// domain of fewer than 4e9 cells): each (key, index) packed in one u64,
/// key high, so that the numbers sort as the pairs do. The order is the
/// same either way.
pub fn sort_by_cell_in(
    lattice: &CellLattice,
    pos: &[Vec3],
    scratch: &mut [u64],
    order: &mut [u32],
) -> OccupiedCells {
    let cells = lattice.dims.iter().try_fold(1u64, |n, &d| n.checked_mul(d));
    let order = &mut order[..pos.len()];
    if cells.is_some_and(|n| n <= u64::from(u32::MAX)) {
        sort_packed(pos, |p| lattice.key(lattice.coords(p)), scratch, order)
    } else {
        sort_keyed(pos, |p| lattice.key(lattice.coords(p)), order)
    }
}

fn sort_packed(
    pos: &[Vec3],
    key: impl Fn(&Vec3) -> u64 + Sync,
    scratch: &mut [u64],
    order: &mut [u32],
) -> OccupiedCells {
    let packed = &mut scratch[..pos.len()];
    packed
        .par_iter_mut()
        .zip(pos.par_iter())
        .enumerate()
        .for_each(|(i, (k, p))| *k = key(p) << 32 | i as u64);
    // The keys are unique, so any sort gives the same order.
    if packed.len() < PARALLEL_SORT_MIN {
        sort_in_halves(packed);
    } else {
        packed.par_sort_unstable();
    }
    // The low half is the index.
    (order.par_iter_mut())
        .zip(packed.par_iter())
        .for_each(|(o, &k)| *o = k as u32);
    occupied_cells(packed.iter().map(|&k| k >> 32))
}

/// Sorts distinct `keys` as two halves side by side (std's stable sort, which
/// merges the runs a re-sort finds), then merges where they overlap: after
/// a re-sort the halves meet in a few keys, so that merge is short.
fn sort_in_halves(keys: &mut [u64]) {
    let mid = keys.len() / 2;
    if mid == 0 {
        return;
    }
    let (left, right) = keys.split_at_mut(mid);
    awake_pool::join(|| left.sort(), || right.sort());
    // left[..from] lie below all of the right half, right[to..] above all
    // of the left: only left[from..] and right[..to] are out of place.
    let from = left.partition_point(|&k| k < right[0]);
    let to = right.partition_point(|&k| k < left[mid - 1]);
    if from == mid {
        return;
    }
    let (a, b) = (&left[from..], &right[..to]);
    let mut merged = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if a[i] < b[j] {
            merged.push(a[i]);
            i += 1;
        } else {
            merged.push(b[j]);
            j += 1;
        }
    }
    merged.extend_from_slice(&a[i..]);
    merged.extend_from_slice(&b[j..]);
    keys[from..mid + to].copy_from_slice(&merged);
}

/// The sort of a lattice whose keys need 64 bits: (key, index) pairs of 16
/// bytes, allocated.
fn sort_keyed(pos: &[Vec3], key: impl Fn(&Vec3) -> u64 + Sync, order: &mut [u32]) -> OccupiedCells {
    let mut keyed: Vec<(u64, u32)> = pos
        .par_iter()
        .enumerate()
        .map(|(i, p)| (key(p), i as u32))
        .collect();
    keyed.par_sort_unstable();
    for (o, &(_, i)) in order.iter_mut().zip(&keyed) {
        *o = i;
    }
    occupied_cells(keyed.iter().map(|&(k, _)| k))
}

/// The occupied cells of a sorted set from its particles' keys, in order.
fn occupied_cells(sorted_keys: impl Iterator<Item = u64>) -> OccupiedCells {
    let mut cells = OccupiedCells::default();
    let mut n = 0;
    for (i, k) in sorted_keys.enumerate() {
        if cells.keys.last() != Some(&k) {
            cells.keys.push(k);
            cells.starts.push(i as u32);
        }
        n = i + 1;
    }
    cells.starts.push(n as u32);
    cells
}

/// Which occupied cell each particle of a sorted set lies in.
pub fn cell_of_particle(cells: &OccupiedCells) -> Vec<u32> {
    let mut out = Vec::with_capacity(*cells.starts.last().unwrap_or(&0) as usize);
    for u in 0..cells.keys.len() {
        out.extend(std::iter::repeat_n(
            u as u32,
            (cells.starts[u + 1] - cells.starts[u]) as usize,
        ));
    }
    out
}

/// Calls `f(b, r_ab, r2)` for every particle b of `pos_b` in `ranges` closer to
/// `pos_a` than the support (r2 < support^2). The kernel is zero beyond.
#[inline(always)]
pub fn for_each_neighbour(
    ranges: RangeList<'_>,
    pos_a: &Vec3,
    pos_b: &[Vec3],
    support2: f64,
    mut f: impl FnMut(usize, Vec3, f64),
) {
    for range in ranges.iter() {
        for (b, pb) in pos_b[range.clone()].iter().enumerate() {
            let rab = pos_a - pb;
            let r2 = rab.norm_squared();
            if r2 < support2 {
                f(range.start + b, rab, r2);
            }
        }
    }
}

/// Marks set from every thread at once: scratch, all clear between uses
/// (each use clears what it set), so a clone starts empty.
#[derive(Debug, Default)]
struct Marks(Vec<AtomicBool>);

impl Clone for Marks {
    fn clone(&self) -> Self {
        Self::default()
    }
}

/// The neighbour structure of one step: fluid sorted by cell, the (static)
/// boundary sorted by cell, and for each occupied cell its 3x3x3 block ranges.
///
/// Only the *active* boundary takes part in a step: the boundary cells with
/// fluid in their 3x3x3 block. The block relation is symmetric, so these are
/// exactly the boundary particles any fluid particle can see; the rest of a
/// 15 km DEM has no fluid neighbour, a zero density rate, and costs nothing.
#[derive(Clone, Debug)]
pub struct NeighbourGrid {
    pub lattice: CellLattice,
    pub fluid_cells: OccupiedCells,
    /// The x that hold fluid cells, ascending ([`OccupiedCells::layers`]).
    pub fluid_layers: Vec<u64>,
    pub boundary_cells: OccupiedCells,
    /// Per fluid cell: fluid ranges of the forward half of its block
    /// ([`OccupiedCells::forward_block`]; the fluid's pairs are each
    /// evaluated once).
    pub fluid_forward: Vec<ForwardRanges>,
    /// Per fluid cell: its entry in its chunk's `fluid_boundary_blocks`,
    /// or [`NO_WALLS`] when no boundary particle is in its block (the
    /// interior's cells: 4 bytes each instead of a block's 76).
    fluid_boundary_slot: Vec<u32>,
    /// Per chunk of [`CELLS_PER_CHUNK`] fluid cells: the boundary ranges of
    /// the blocks of its cells that have any, in cell order
    /// ([`NeighbourGrid::fluid_boundary`]). Kept from step to step, so that
    /// the chunks' lists allocate only when they grow.
    fluid_boundary_blocks: Vec<Vec<CellRanges>>,
    /// The active boundary particles, ascending.
    pub active_boundary: Vec<u32>,
    /// For each active boundary particle, its entry in `boundary_fluid`.
    pub active_boundary_cell: Vec<u32>,
    /// Per active boundary cell: fluid ranges of its block (empty unless
    /// [`NeighbourGrid::set_boundary_blocks`] wants them).
    pub boundary_fluid: Vec<CellRanges>,
    /// Per active boundary cell: the occupied boundary cell it is.
    pub active_boundary_cells: Vec<u32>,
    /// Per occupied boundary cell: seen by a fluid cell this step (marked by
    /// the block builders on every thread; kept from step to step, so that
    /// marking allocates nothing).
    boundary_cell_seen: Marks,
    /// Whether `boundary_fluid` is built.
    boundary_blocks: bool,
}

/// A fluid cell with no boundary particle in its block.
const NO_WALLS: u32 = u32::MAX;

/// Boundary cells' marks listed per piece of work.
const MARKS_PER_CHUNK: usize = 1 << 14;

/// Fluid cells per list of boundary blocks: enough for a list to be worth
/// its handling, few enough that 10,000 particles are tens of chunks.
const CELLS_PER_CHUNK: usize = 64;

impl NeighbourGrid {
    /// The boundary ranges of fluid cell `u`'s block (empty for most).
    #[inline]
    pub fn fluid_boundary(&self, u: usize) -> RangeList<'_> {
        match self.fluid_boundary_slot[u] {
            NO_WALLS => RangeList(&[]),
            k => self.fluid_boundary_blocks[u / CELLS_PER_CHUNK][k as usize].list(),
        }
    }

    /// Sorts the boundary once; the fluid is sorted by [`NeighbourGrid::update_fluid`].
    pub fn new(lattice: CellLattice, boundary_pos: &[Vec3]) -> (Self, Vec<u32>) {
        let (order, boundary_cells) = sort_by_cell(&lattice, boundary_pos);
        let grid = Self {
            lattice,
            fluid_cells: OccupiedCells::default(),
            fluid_layers: Vec::new(),
            boundary_cells,
            fluid_forward: Vec::new(),
            fluid_boundary_slot: Vec::new(),
            fluid_boundary_blocks: Vec::new(),
            active_boundary: Vec::new(),
            active_boundary_cell: Vec::new(),
            boundary_fluid: Vec::new(),
            active_boundary_cells: Vec::new(),
            boundary_cell_seen: Marks::default(),
            boundary_blocks: true,
        };
        (grid, order)
    }

    /// Whether [`NeighbourGrid::update_fluid`] builds `boundary_fluid`, each
    /// active boundary cell's fluid block (yes unless told otherwise): only
    /// what walls compute from the fluid around them needs it (their
    /// density from the fluid, [`crate::continuity::boundary_density_rate`]);
    /// the walls' continuity in the fluid pass does not.
    pub fn set_boundary_blocks(&mut self, wanted: bool) {
        self.boundary_blocks = wanted;
        if !wanted {
            // The room of those built before (a run's start builds them).
            self.boundary_fluid = Vec::new();
        }
    }

    /// Rebuilds the fluid side of the grid; returns the permutation the caller
    /// must apply to every fluid array (positions must be sorted to match).
    pub fn update_fluid(&mut self, fluid_pos: &[Vec3]) -> Vec<u32> {
        let mut order = vec![0; fluid_pos.len()];
        self.update_fluid_in(fluid_pos, &mut vec![0; fluid_pos.len()], &mut order);
        order
    }

    /// [`NeighbourGrid::update_fluid`] into buffers the caller has free:
    /// the permutation into `order`, the sort's keys into `scratch`
    /// ([`sort_by_cell_in`]). The blocks are built into last step's lists, so
    /// that the two are not held at once (at 1M fluid particles 13 MB).
    pub fn update_fluid_in(&mut self, fluid_pos: &[Vec3], scratch: &mut [u64], order: &mut [u32]) {
        let cells = sort_by_cell_in(&self.lattice, fluid_pos, scratch, order);
        self.fluid_layers = cells.layers(&self.lattice);
        self.fluid_cells = cells;
        let lattice = &self.lattice;
        let (fc, bc) = (&self.fluid_cells, &self.boundary_cells);
        let n = fc.cell_count();
        self.fluid_forward.resize(n, ForwardRanges::default());
        self.fluid_boundary_slot.resize(n, NO_WALLS);
        // Boundary cells seen by some fluid cell (each seen up to 27 times):
        // marked as the blocks are built (the same marks in any order),
        // then listed in order (ascending, each once). All clear between
        // steps: only those set are cleared, once listed (on a DEM, far
        // fewer than the boundary's cells).
        let seen = &mut self.boundary_cell_seen.0;
        seen.resize_with(bc.cell_count(), || AtomicBool::new(false));
        let seen = &*seen;
        // Each chunk of cells keeps the boundary blocks of its cells that
        // have walls, in order: found once, where they are found (the
        // terrain's cells nearly all have walls), and nothing to gather.
        let chunks = n.div_ceil(CELLS_PER_CHUNK);
        self.fluid_boundary_blocks.resize_with(chunks, Vec::new);
        (
            self.fluid_forward.par_chunks_mut(CELLS_PER_CHUNK),
            self.fluid_boundary_slot.par_chunks_mut(CELLS_PER_CHUNK),
            self.fluid_boundary_blocks.par_iter_mut(),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(c, (forward, slots, blocks))| {
                blocks.clear();
                let mut from = BlockSearch::default();
                for (k, (forward, slot)) in forward.iter_mut().zip(slots).enumerate() {
                    let u = c * CELLS_PER_CHUNK + k;
                    *forward = fc.forward_block(lattice, u);
                    let (boundary, cells) =
                        bc.block_with_cells(lattice, fc.coords(lattice, u), &mut from);
                    for run in cells.iter() {
                        seen[run]
                            .iter()
                            .for_each(|s| s.store(true, Ordering::Relaxed));
                    }
                    *slot = if boundary.len == 0 {
                        NO_WALLS
                    } else {
                        blocks.push(boundary);
                        blocks.len() as u32 - 1
                    };
                }
            });
        let active: Vec<u32> = (seen.par_chunks(MARKS_PER_CHUNK).enumerate())
            .flat_map_iter(|(c, marks)| {
                let first = c * MARKS_PER_CHUNK;
                (marks.iter().enumerate()).filter_map(move |(k, s)| {
                    s.load(Ordering::Relaxed).then_some((first + k) as u32)
                })
            })
            .collect();
        active
            .par_iter()
            .for_each(|&u| seen[u as usize].store(false, Ordering::Relaxed));
        self.boundary_fluid.clear();
        if self.boundary_blocks {
            active
                .par_iter()
                .map(|&u| fc.block(lattice, bc.coords(lattice, u as usize)))
                .collect_into_vec(&mut self.boundary_fluid);
        }
        self.list_active_boundary(&active);
        self.active_boundary_cells = active;
    }

    /// The walls of the `active` boundary cells into `active_boundary`, each
    /// with its entry in `active_boundary_cell`: whole cells at a time, in
    /// groups of cells written in parallel (10^5 walls a step on Malpasset
    /// at 10 m).
    fn list_active_boundary(&mut self, active: &[u32]) {
        const GROUP: usize = 256;
        let bc = &self.boundary_cells;
        let mut total = 0;
        let firsts: Vec<usize> = (active.iter())
            .map(|&u| {
                let first = total;
                total += bc.particles(u as usize).len();
                first
            })
            .collect();
        self.active_boundary.resize(total, 0);
        self.active_boundary_cell.resize(total, 0);
        let (mut walls, mut cells) = (
            &mut self.active_boundary[..],
            &mut self.active_boundary_cell[..],
        );
        let mut groups = Vec::with_capacity(active.len().div_ceil(GROUP));
        for g in (0..active.len()).step_by(GROUP) {
            let len = firsts.get(g + GROUP).copied().unwrap_or(total) - firsts[g];
            let (w, rest) = std::mem::take(&mut walls).split_at_mut(len);
            walls = rest;
            let (c, rest) = std::mem::take(&mut cells).split_at_mut(len);
            cells = rest;
            groups.push((g, w, c));
        }
        groups.into_par_iter().for_each(|(g, walls, cells)| {
            let mut at = 0;
            for (k, &u) in active.iter().enumerate().skip(g).take(GROUP) {
                let range = bc.particles(u as usize);
                let len = range.len();
                for (w, i) in walls[at..at + len].iter_mut().zip(range) {
                    *w = i as u32;
                }
                cells[at..at + len].fill(k as u32);
                at += len;
            }
        });
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Two sorted halves merged where they overlap are the whole sort: keys
    /// in order, reversed, nearly sorted (a re-sort) and scattered, of odd
    /// and even lengths, on a pool of two threads.
    #[test]
    fn sorting_in_halves_is_sorting() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        for n in [0u64, 1, 2, 3, 10, 1001, 4096] {
            let ascending: Vec<u64> = (0..n).map(|i| 3 * i + 7).collect();
            let reversed: Vec<u64> = ascending.iter().rev().copied().collect();
            let mut nearly = ascending.clone();
            for i in (1..nearly.len()).step_by(5) {
                nearly.swap(i - 1, i);
            }
            // Swaps across the middle too.
            if n > 4 {
                let mid = n as usize / 2;
                nearly.swap(mid - 2, mid + 1);
            }
            let scattered: Vec<u64> = (0..n).map(|i| (i * 7919 + 13) % 100_003).collect();
            for keys in [ascending, reversed, nearly, scattered] {
                let mut expected = keys.clone();
                expected.sort_unstable();
                let mut got = keys.clone();
                pool.install(|| sort_in_halves(&mut got));
                assert_eq!(got, expected, "{n} keys from {keys:?}");
            }
        }
    }

    #[test]
    fn gallop_and_seek_agree_with_a_binary_search() {
        // Sorted, with runs of equal keys and gaps.
        let mut keys: Vec<u64> = (0..300u64).map(|i| i * i % 1000 / 3).collect();
        keys.sort();
        for target in [0, 1, 5, 77, 150, 332, 333, 400] {
            let expected = keys.partition_point(|&k| k < target);
            // gallop from any start up to the answer; seek from any start,
            // past the answer and past the end too.
            for from in 0..=keys.len() + 2 {
                let sought = seek(&keys, from, |k| k < target);
                assert_eq!(sought, expected, "seek {target} from {from}");
                if from <= expected {
                    let galloped = gallop(&keys, from, |k| k < target);
                    assert_eq!(galloped, expected, "gallop {target} from {from}");
                }
            }
        }
        assert_eq!(gallop(&[], 0, |k| k < 3), 0);
        assert_eq!(seek(&[], 5, |k| k < 3), 0);
    }

    /// `n` pseudo-random points (a deterministic LCG from `seed`) in the box
    /// [0, extent].
    pub(crate) fn pseudo_random_points(n: usize, seed: u64, extent: Vec3) -> Vec<Vec3> {
        let mut s = seed;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| Vec3::new(rnd() * extent.x, rnd() * extent.y, rnd() * extent.z))
            .collect()
    }

    /// The keys packed in one u64 sort as the (key, index) pairs do: the
    /// same permutation and cells as the 64-bit keys' sort, into a scratch
    /// longer than the set and holding anything, and for no particles.
    #[test]
    fn the_packed_sort_is_the_pairs_sort() {
        let pts = pseudo_random_points(5000, 99, Vec3::new(2.0, 1.0, 0.5));
        let lattice = CellLattice::new(Vec3::zeros(), Vec3::new(2.0, 1.0, 0.5), 0.1);
        let key = |p: &Vec3| lattice.key(lattice.coords(p));
        let mut order = vec![0; pts.len()];
        let cells = sort_keyed(&pts, key, &mut order);
        let mut scratch = vec![u64::MAX; pts.len() + 7];
        let mut packed_order = vec![u32::MAX; pts.len() + 3];
        let packed_cells = sort_by_cell_in(&lattice, &pts, &mut scratch, &mut packed_order);
        assert_eq!(packed_order[..pts.len()], order);
        assert!(packed_order[pts.len()..].iter().all(|&i| i == u32::MAX));
        assert_eq!(
            (packed_cells.keys, packed_cells.starts),
            (cells.keys, cells.starts)
        );
        let empty = sort_by_cell_in(&lattice, &[], &mut [], &mut []);
        assert!(empty.keys.is_empty() && empty.starts == [0]);
    }

    #[test]
    fn finds_exactly_the_brute_force_neighbours() {
        // Pseudo-random points, compared with an O(n^2) search.
        let pts = pseudo_random_points(2000, 12345, Vec3::new(3.0, 2.0, 1.0));
        let support = 0.2;
        let lattice = CellLattice::new(Vec3::zeros(), Vec3::new(3.0, 2.0, 1.0), support);
        let (order, cells) = sort_by_cell(&lattice, &pts);
        let sorted: Vec<Vec3> = order.iter().map(|&i| pts[i as usize]).collect();
        let cell_of = cell_of_particle(&cells);
        for a in (0..sorted.len()).step_by(7) {
            let ranges = cells.block(&lattice, cells.coords(&lattice, cell_of[a] as usize));
            let mut found = Vec::new();
            for_each_neighbour(
                ranges.list(),
                &sorted[a],
                &sorted,
                support * support,
                |b, _, _| found.push(b),
            );
            found.sort();
            let brute: Vec<usize> = (0..sorted.len())
                .filter(|&b| (sorted[a] - sorted[b]).norm_squared() < support * support)
                .collect();
            assert_eq!(found, brute);
        }
    }

    /// Over the forward halves of the blocks, every pair of particles within
    /// the support is met exactly once, in the cell of the one first in key
    /// order (so never a particle with itself, whose own cell comes first
    /// in its forward half); and the layers are the cells by x.
    #[test]
    fn forward_blocks_meet_every_pair_once() {
        // Sparse enough that some cells are empty, and with a gap in x.
        let extent = Vec3::new(1.2, 0.8, 0.6);
        let pts: Vec<Vec3> = pseudo_random_points(3000, 77, extent)
            .into_iter()
            .filter(|p| !(0.5..0.62).contains(&p.x))
            .collect();
        let support = 0.1;
        let lattice = CellLattice::new(Vec3::zeros(), extent, support);
        let (order, cells) = sort_by_cell(&lattice, &pts);
        let sorted: Vec<Vec3> = order.iter().map(|&i| pts[i as usize]).collect();
        let s2 = support * support;
        let mut met = std::collections::HashMap::new();
        for u in 0..cells.cell_count() {
            let ranges = cells.forward_block(&lattice, u);
            let own = cells.particles(u);
            assert_eq!(ranges.iter().next().map(|r| r.start), Some(own.start));
            for a in own {
                // In the own cell, only those after a (as the pass does).
                for range in ranges.iter() {
                    for b in range.start.max(a + 1)..range.end {
                        if (sorted[a] - sorted[b]).norm_squared() < s2 {
                            *met.entry((a, b)).or_insert(0) += 1;
                        }
                    }
                }
            }
        }
        let mut expected = 0;
        for a in 0..sorted.len() {
            for b in a + 1..sorted.len() {
                if (sorted[a] - sorted[b]).norm_squared() < s2 {
                    expected += 1;
                    assert_eq!(met.get(&(a, b)), Some(&1), "pair {a} {b}");
                }
            }
        }
        assert_eq!(met.len(), expected);
        assert!(expected > 5 * sorted.len(), "{expected} pairs");
        let layers = cells.layers(&lattice);
        let mut xs: Vec<u64> = sorted.iter().map(|p| lattice.coords(p)[0]).collect();
        xs.sort();
        xs.dedup();
        assert_eq!(layers, xs);
        assert!(layers.windows(2).any(|w| w[1] > w[0] + 1), "no gap in x");
    }

    /// The active boundary is exactly the boundary particles whose cell is
    /// within one cell of a fluid particle's, in ascending order, and so
    /// holds every boundary particle within the support of some fluid
    /// particle; the block of every fluid cell holds the fluid around it.
    #[test]
    fn the_active_boundary_is_every_boundary_cell_next_to_fluid() {
        // Small cells: the boundary's marks are several chunks.
        let support = 0.03;
        let lattice = CellLattice::new(Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0), support);
        let walls = pseudo_random_points(40_000, 7, Vec3::new(1.0, 1.0, 1.0));
        let (mut grid, order) = NeighbourGrid::new(lattice, &walls);
        assert!(grid.boundary_cells.cell_count() > MARKS_PER_CHUNK);
        let walls: Vec<Vec3> = order.iter().map(|&i| walls[i as usize]).collect();
        // The same grid twice, the fluid moved away between: the first
        // step's marks must not stay.
        for corner in [Vec3::new(0.2, 0.1, 0.4), Vec3::new(0.6, 0.45, 0.1)] {
            let fluid: Vec<Vec3> = pseudo_random_points(300, 8, Vec3::new(0.3, 0.5, 0.2))
                .into_iter()
                .map(|p| p + corner)
                .collect();
            let fluid_order = grid.update_fluid(&fluid);
            let fluid: Vec<Vec3> = fluid_order.iter().map(|&i| fluid[i as usize]).collect();
            let next_to = |a: [u64; 3], b: [u64; 3]| (0..3).all(|k| a[k].abs_diff(b[k]) <= 1);
            let fluid_cells: Vec<[u64; 3]> = fluid.iter().map(|f| lattice.coords(f)).collect();
            let expected: Vec<u32> = (0..walls.len())
                .filter(|&i| {
                    let c = lattice.coords(&walls[i]);
                    fluid_cells.iter().any(|&f| next_to(f, c))
                })
                .map(|i| i as u32)
                .collect();
            assert!(!expected.is_empty() && expected.len() < walls.len() / 2);
            assert_eq!(grid.active_boundary, expected);
            for (i, w) in walls.iter().enumerate() {
                if fluid
                    .iter()
                    .any(|f| (f - w).norm_squared() < support * support)
                {
                    assert!(grid.active_boundary.binary_search(&(i as u32)).is_ok());
                }
            }
            // Each active particle's entry lists its own cell's fluid block.
            for (n, &i) in grid.active_boundary.iter().enumerate() {
                let k = grid.active_boundary_cell[n] as usize;
                let u = grid.active_boundary_cells[k] as usize;
                assert!(grid.boundary_cells.particles(u).contains(&(i as usize)));
            }
        }
    }

    /// Each fluid cell's wall ranges are the walls in its block, kept only
    /// for the cells that have some: here a floor under a deep layer, so
    /// the upper cells have none.
    #[test]
    fn each_fluid_cell_lists_the_walls_of_its_block() {
        let support = 0.1;
        let lattice = CellLattice::new(Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0), support);
        let floor = pseudo_random_points(2000, 5, Vec3::new(1.0, 1.0, 0.1));
        let fluid: Vec<Vec3> = pseudo_random_points(3000, 6, Vec3::new(0.6, 0.6, 0.6))
            .into_iter()
            .map(|p| p + Vec3::new(0.2, 0.2, 0.1))
            .collect();
        let (mut grid, order) = NeighbourGrid::new(lattice, &floor);
        let floor: Vec<Vec3> = order.iter().map(|&i| floor[i as usize]).collect();
        let fluid_order = grid.update_fluid(&fluid);
        let fluid: Vec<Vec3> = fluid_order.iter().map(|&i| fluid[i as usize]).collect();
        let next_to = |a: [u64; 3], b: [u64; 3]| (0..3).all(|k| a[k].abs_diff(b[k]) <= 1);
        let (mut with, mut without) = (0, 0);
        for u in 0..grid.fluid_cells.cell_count() {
            let c = lattice.coords(&fluid[grid.fluid_cells.particles(u).start]);
            let expected: Vec<usize> = (0..floor.len())
                .filter(|&i| next_to(lattice.coords(&floor[i]), c))
                .collect();
            let listed: Vec<usize> = grid.fluid_boundary(u).iter().flatten().collect();
            assert_eq!(listed, expected, "cell {u} at {c:?}");
            if listed.is_empty() {
                without += 1;
            } else {
                with += 1;
            }
        }
        assert!(
            with > 0 && without > with,
            "{with} with walls, {without} without"
        );
        let kept: usize = grid.fluid_boundary_blocks.iter().map(Vec::len).sum();
        assert_eq!(kept, with);
    }
}
