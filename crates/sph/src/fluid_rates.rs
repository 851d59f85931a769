//! The fluid's rates in one pass over its pairs: for every fluid particle
//! a, d rho_a / dt by continuity (eq. 3, with density diffusion when the
//! scheme has it) and d v_a / dt by momentum (eq. 4), both at the predicted
//! state.
//!
//! The two equations visit the same pairs with the same kernel gradient, so
//! one traversal evaluates both: the neighbour search, r_ab, |r_ab| and
//! grad_a W_ab are paid once per pair instead of twice. And each fluid pair
//! is evaluated once for both of its particles: the terms are symmetric or
//! antisymmetric in a and b, so a's share and b's cost a few
//! multiplications more than one of them. A fluid particle finds its fluid
//! neighbours in the forward half of its cell's block only
//! ([`OccupiedCells::forward_block`]), after itself in its own cell; its
//! walls, which take no share here, in the whole block.
//!
//! The per-pair terms live in their own modules ([`continuity::pair_rate`],
//! [`MomentumTerms::pair_factors_both`], [`DensityDiffusion::pair_both`]),
//! written once over [`Real`]; this module walks the pairs: a particle's
//! neighbours are collected into batches ([`crate::neighbour_batch`]) and
//! the terms evaluated four pairs at a time ([`F64x4`]). a's shares are
//! summed lane by lane and added to a's sums when its pairs are done; b's
//! are added to b's sums pair by pair.
//!
//! The fluid-wall pairs give each wall particle its continuity rate (eq. 3
//! summed over the wall's fluid neighbours: m_a v_wa . grad_w W_wa, the
//! same product as the fluid's share with the fluid's mass), added into the
//! wall's rate, so the walls need no pass of their own.
//!
//! Writing into b and into walls makes the pass a scatter, so it runs over
//! bands of cells (a few rows of y in one layer of x,
//! [`OccupiedCells::layers`]) that reach only their own and the
//! neighbouring rows and layers (`plan_bands`), and each band waits only
//! for the earlier bands it shares a particle with ([`crate::band_schedule`]):
//! the bands are numbered in six phases whose bands write into disjoint
//! particles, so a chain of waits is at most six bands long. Each
//! particle's sums get their terms in an order fixed by the cells alone,
//! whatever the threads do: the results do not depend on the thread count.
//!
//! The fluid's rates are stored in f32 ([`FluidRate`]), but summed in f64:
//! each band sums its shares into an f64 buffer of its own and adds it into
//! the records when it is done (`Staged`), so that a record is rounded at
//! most four times per evaluation, not once per pair.
//!
//! Every pair's terms are bit for bit what one pair at a time computes;
//! only the order of the sums and those roundings differ from a
//! pair-by-pair loop (which the flow then amplifies; README, Performance).

use crate::band_schedule::{Schedule, Shared};
use crate::continuity;
use crate::density_diffusion::DensityDiffusion;
use crate::interaction::{PairSets, SetView};
use crate::kernel::SmoothingKernel;
use crate::momentum::{ForcePower, MomentumTerms, Neighbour, Particle};
use crate::neighbour_batch::{
    Candidates, NeighbourBatch, Scratch, bounding_box, for_each_batch, lanes_of, lanes_of3,
};
use crate::neighbour_grid::NeighbourGrid;
#[cfg(doc)]
use crate::neighbour_grid::OccupiedCells;
use crate::particles::Vec3;
use crate::simd::{F64x4, Real, splat3};
use nalgebra::Vector3;
use std::ops::Range;
use std::sync::{Mutex, PoisonError};

/// One fluid particle's rates, d rho / dt (eq. 3, with diffusion) and
/// d v / dt (eq. 4, with gravity), stored in f32: 16 bytes instead of 32.
///
/// The pass sums every share in f64 and rounds only where it adds a band's
/// sums into the record ([`FluidRate::add`]): at most four times per
/// particle and evaluation (`Staged`); bed friction, where the scheme has
/// it, adds its drag once more (`bed_friction`). The rates are read back as
/// f64.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(16))]
pub struct FluidRate {
    /// d rho / dt [kg/(m^3 s)].
    pub drho: f32,
    /// d v / dt [m/s^2].
    pub acc: [f32; 3],
}

// SAFETY: four f32 in a `repr(C)` struct of 16 bytes, aligned to 16: no
// padding, and every bit pattern (all zeros included) is a valid value.
unsafe impl bytemuck::Zeroable for FluidRate {}
unsafe impl bytemuck::Pod for FluidRate {}
const _: () = assert!(std::mem::size_of::<FluidRate>() == 16);

impl FluidRate {
    /// The stored form of d rho / dt `drho` and d v / dt `acc`.
    pub fn new(drho: f64, acc: &Vec3) -> Self {
        Self {
            drho: drho as f32,
            acc: [acc.x as f32, acc.y as f32, acc.z as f32],
        }
    }

    /// d rho / dt.
    #[inline(always)]
    pub fn drho(&self) -> f64 {
        self.drho as f64
    }

    /// d v / dt.
    #[inline(always)]
    pub fn acc(&self) -> Vec3 {
        let [x, y, z] = self.acc;
        Vec3::new(x as f64, y as f64, z as f64)
    }

    /// Adds `share`, (d rho / dt, d v / dt) in f64, rounding each lane once.
    #[inline(always)]
    pub fn add(&mut self, share: &F64x4) {
        let [d, x, y, z] = share.0;
        self.drho = (self.drho as f64 + d) as f32;
        for (a, s) in self.acc.iter_mut().zip([x, y, z]) {
            *a = (*a as f64 + s) as f32;
        }
    }

    /// Every lane is finite.
    pub fn is_finite(&self) -> bool {
        self.drho.is_finite() && self.acc.iter().all(|a| a.is_finite())
    }
}

/// Where the pass writes: one entry per fluid particle, and the walls'
/// density rates.
pub struct FluidRatesOut<'a> {
    /// Per fluid particle, its rates with gravity ([`FluidRate`]; resized
    /// to the fluid, so that the caller's array is reused from call to
    /// call).
    pub rates: &'a mut Vec<FluidRate>,
    /// d rho / dt of every boundary particle (eq. 3 over its fluid
    /// neighbours): those of the active boundary must be zero on entry and
    /// are summed here; the others have no fluid neighbour and stay zero.
    pub drho_boundary: &'a mut [f64],
    /// If given, each fluid particle's kernel sums at the predicted state
    /// (resized to the fluid), one record per particle: see [`SurfaceSums`].
    pub surface_sums: Option<&'a mut Vec<F64x4>>,
}

/// The lanes of a `FluidRatesOut::surface_sums` record, all sums of
/// volumes V_b = m_b / rho_b over a's support.
pub struct SurfaceSums;

impl SurfaceSums {
    /// sum_b V_b W_ab over the fluid (a itself included) and the walls: the
    /// free-surface test ([`crate::free_surface`]).
    pub const VOLUME: usize = 0;
    /// sum_b V_b W_2D(r_ab horizontal) over the fluid, a included: the
    /// depth of water over a's patch of ground ([`crate::bed_friction`]).
    pub const DEPTH: usize = 1;
    /// sum_w V_w W_aw over the walls: how far a's support reaches into the
    /// ground ([`crate::bed_friction`]).
    pub const WALL: usize = 2;
}

/// What the pass found besides the rates.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FluidRatesReport {
    /// Pairs within the support that the momentum equation evaluated (the
    /// "interactions" of the run report: fluid-fluid pairs without the
    /// particle itself, counted once for each of their particles, and
    /// fluid-boundary pairs).
    pub interactions: u64,
    /// The power of the pressure and viscous forces on all the fluid,
    /// sum m_a v_a . a_a (the energy budget's rates).
    pub power: ForcePower,
}

/// Evaluates continuity and momentum for every fluid particle.
pub fn fluid_rates<K: SmoothingKernel>(
    sets: &PairSets<'_, K>,
    diffusion: Option<&DensityDiffusion>,
    terms: &MomentumTerms,
    out: FluidRatesOut<'_>,
) -> FluidRatesReport {
    fluid_rates_planned(&BandPlan::new(sets.grid), sets, diffusion, terms, out)
}

/// [`fluid_rates`] over bands planned before, from the same grid as
/// `sets.grid` (so that the plan can be made while other work runs: the
/// simulation makes it beside the re-sort's gathers).
pub fn fluid_rates_planned<K: SmoothingKernel>(
    plan: &BandPlan,
    sets: &PairSets<'_, K>,
    diffusion: Option<&DensityDiffusion>,
    terms: &MomentumTerms,
    out: FluidRatesOut<'_>,
) -> FluidRatesReport {
    // Dispatched once per pass, so that the pair loop has no branch on them.
    match (diffusion, out.surface_sums.is_some()) {
        (Some(d), false) => fluid_rates_with::<K, false>(plan, sets, Some(d), terms, out),
        (None, false) => fluid_rates_with::<K, false>(plan, sets, None, terms, out),
        (Some(d), true) => fluid_rates_with::<K, true>(plan, sets, Some(d), terms, out),
        (None, true) => fluid_rates_with::<K, true>(plan, sets, None, terms, out),
    }
}

/// The fluid pass's bands of cells and the order they run in, from the grid
/// alone (`plan_bands`, `schedule`).
pub struct BandPlan {
    bands: Vec<Band>,
    schedule: Schedule,
}

impl BandPlan {
    pub fn new(grid: &NeighbourGrid) -> Self {
        let bands = plan_bands(grid);
        let schedule = schedule(&bands);
        Self { bands, schedule }
    }
}

/// `VOLUME`: whether the pass also sums each particle's kernel sums of
/// volumes (`FluidRatesOut::surface_sums`).
#[inline(always)]
fn fluid_rates_with<K: SmoothingKernel, const VOLUME: bool>(
    plan: &BandPlan,
    sets: &PairSets<'_, K>,
    diffusion: Option<&DensityDiffusion>,
    terms: &MomentumTerms,
    out: FluidRatesOut<'_>,
) -> FluidRatesReport {
    let FluidRatesOut {
        rates: sums,
        drho_boundary,
        surface_sums,
    } = out;
    let n = sets.fluid.pos.len();
    // Zero: the bands add into the records.
    sums.clear();
    sums.resize(n, FluidRate::default());
    let mut no_sums: Vec<F64x4> = Vec::new();
    let surface_sums = match surface_sums {
        Some(v) => {
            v.clear();
            v.resize(n, F64x4::default());
            v
        }
        None => &mut no_sums,
    };
    // The vertical, for the plane sums: down along gravity (-z without it).
    let g = terms.gravity.norm();
    let down = if g > 0.0 {
        terms.gravity / g
    } else {
        -Vec3::z()
    };
    let BandPlan { bands, schedule } = plan;
    let workers = Workers::new();
    let (fluid, walls) = (Shared::new(sums), Shared::new(drho_boundary));
    let volumes = Shared::new(surface_sums);
    let reports: Vec<Mutex<FluidRatesReport>> = bands.iter().map(|_| Mutex::default()).collect();
    schedule.run(|k| {
        let band = &bands[k];
        // SAFETY: the schedule orders every two bands that write into the
        // same particle of either set (`schedule`), so no two parts in use
        // at once overlap.
        let (mut stored, walls, volume) = unsafe {
            (
                Window::of(&fluid, &band.fluid),
                Window::of(&walls, &band.walls),
                VOLUME.then(|| Window::of(&volumes, &band.fluid)),
            )
        };
        workers.with(|Worker { scratch, staging }| {
            let mut sums = BandSums {
                fluid: Staged::zeroed_like(&stored, staging),
                walls,
                volume,
            };
            let mut found = FluidRatesReport::default();
            for cell in band.cells.clone() {
                cell_pairs::<K, VOLUME>(
                    sets, diffusion, terms, &down, cell, scratch, &mut sums, &mut found,
                );
            }
            sums.fluid.add_into(&mut stored);
            *reports[k].lock().unwrap_or_else(PoisonError::into_inner) = found;
        })
    });
    // Added in band order: the same sum whatever the threads did.
    let reports = reports.into_iter();
    (reports.map(|r| r.into_inner().unwrap_or_else(PoisonError::into_inner))).fold(
        FluidRatesReport::default(),
        |total, job| FluidRatesReport {
            interactions: total.interactions + job.interactions,
            power: ForcePower {
                pressure: total.power.pressure + job.power.pressure,
                viscous: total.power.viscous + job.power.viscous,
            },
        },
    )
}

/// Rows of cells per band, at least two (see [`plan_bands`]), so that a
/// band and the next band of the same parity in its layer never write into
/// the same particles. Chosen from the lattice alone (about 128 bands in
/// all), never from the thread count, so that the order of every sum is
/// fixed by the cells.
fn rows_per_band(grid: &NeighbourGrid) -> u64 {
    let rows = grid.lattice.dims()[1];
    (grid.fluid_layers.len() as u64 * rows / 128).clamp(2, rows.max(2))
}

/// The number of phases: three x colours by two band parities.
const PHASES: usize = 6;

/// A band of cells: those of one layer (one x) in `rows_per_band` rows of
/// y, and the particles whose sums its pairs write into.
struct Band {
    /// `0..PHASES`: the bands of one phase write into disjoint particles.
    phase: usize,
    /// Its layer of cells (x).
    layer: u64,
    cells: Range<usize>,
    /// Fluid: its own rows and the next one in its layer; the rows from one
    /// before to one after it in the next layer (x + 1), if there is one.
    fluid: [Range<usize>; 2],
    /// Walls: the rows from one before to one after it in the layers x - 1,
    /// x and x + 1 (the whole block of each of its cells).
    walls: [Range<usize>; 3],
}

/// The fluid's cells cut into bands. A band's pairs reach the forward half
/// of its cells' fluid blocks ([`OccupiedCells::forward_block`]): its own
/// rows and the next one in its layer, and the rows from one before to one
/// after it in the next layer; and the walls of its cells' whole blocks,
/// the rows from one before to one after it in layers x - 1 to x + 1. So
/// bands of the same x modulo 3 and the same band parity write into
/// disjoint particles of either set, and each of the six phases evaluates
/// its bands side by side.
fn plan_bands(grid: &NeighbourGrid) -> Vec<Band> {
    let (cells, walls, lattice) = (&grid.fluid_cells, &grid.boundary_cells, &grid.lattice);
    let rows = rows_per_band(grid);
    let ny = lattice.dims()[1];
    let fluid = |x, rows| cells.particles_of(&cells.cells_in(lattice, x, rows));
    let wall = |x: Option<u64>, rows| {
        x.map_or(0..0, |x| {
            walls.particles_of(&walls.cells_in(lattice, x, rows))
        })
    };
    let mut bands = Vec::new();
    for &x in &grid.fluid_layers {
        for (b, y0) in (0..ny).step_by(rows as usize).enumerate() {
            let own = cells.cells_in(lattice, x, y0..y0 + rows);
            if own.is_empty() {
                continue;
            }
            let around = y0.saturating_sub(1)..y0 + rows + 1;
            let phase = 2 * (x % 3) as usize + b % 2;
            debug_assert!(phase < PHASES);
            bands.push(Band {
                phase,
                layer: x,
                cells: own,
                fluid: [fluid(x, y0..y0 + rows + 1), fluid(x + 1, around.clone())],
                walls: [
                    wall(x.checked_sub(1), around.clone()),
                    wall(Some(x), around.clone()),
                    wall(Some(x + 1), around),
                ],
            });
        }
    }
    // Phase by phase: a band then waits only for bands of earlier phases
    // (`schedule`), so no chain of waits is longer than six bands.
    bands.sort_by_key(|b| b.phase);
    bands
}

impl Band {
    /// Whether this band and `other` write into a common particle of either
    /// set.
    fn shares_particles_with(&self, other: &Band) -> bool {
        let meet = |a: &Range<usize>, b: &Range<usize>| a.start < b.end && b.start < a.end;
        let any =
            |a: &[Range<usize>], b: &[Range<usize>]| a.iter().any(|a| b.iter().any(|b| meet(a, b)));
        any(&self.fluid, &other.fluid) || any(&self.walls, &other.walls)
    }
}

/// The order the bands run in: each band after the earlier bands (in the
/// order of `bands`) it shares a particle with, so that every particle's
/// sums get their terms in the order of `bands`, however the threads take
/// them ([`crate::band_schedule`]).
///
/// Bands three layers or more apart never share a particle (a band writes
/// into the fluid of its layer and the next, and the walls of the layers
/// from one before to one after it), so only the bands of the two layers
/// either side are looked at.
fn schedule(bands: &[Band]) -> Schedule {
    let mut by_layer: Vec<usize> = (0..bands.len()).collect();
    by_layer.sort_by_key(|&k| bands[k].layer);
    Schedule::new(bands.len(), |k, earlier| {
        let x = bands[k].layer;
        let from = by_layer.partition_point(|&j| bands[j].layer + 2 < x);
        let near = by_layer[from..]
            .iter()
            .take_while(|&&j| bands[j].layer <= x + 2);
        earlier.extend(near.filter(|&&j| j < k && bands[k].shares_particles_with(&bands[j])));
    })
}

/// Some particles' sums: `offset..offset + sums.len()` of their set.
struct Part<'a, T> {
    offset: usize,
    sums: &'a mut [T],
}

/// The sums a band writes into, in `N` parts of ascending particle
/// numbers. For the fluid: d rho / dt and the pair terms of eq. (4)
/// (without gravity) in one record per particle, so that adding a pair's
/// share is one vector addition; for the walls, d rho / dt.
struct Window<'a, T, const N: usize> {
    parts: [Part<'a, T>; N],
}

impl<'a, T, const N: usize> Window<'a, T, N> {
    /// The parts `ranges` (ascending and disjoint) of `sums`.
    ///
    /// # Safety
    /// As [`Shared::part`]: no other window over an overlapping range in
    /// use at once.
    unsafe fn of(sums: &Shared<'a, T>, ranges: &[Range<usize>; N]) -> Self {
        assert!(
            (ranges.iter().filter(|r| !r.is_empty()))
                .zip(ranges.iter().filter(|r| !r.is_empty()).skip(1))
                .all(|(a, b)| a.end <= b.start),
            "{ranges:?} overlap or descend"
        );
        // SAFETY: the parts of one window are disjoint (checked above), and
        // other windows' are the caller's promise.
        let mut parts = ranges.clone().map(|r| Part {
            offset: r.start,
            sums: unsafe { sums.part(r) },
        });
        // An empty part takes the next part's offset (or the end), so that
        // `Window::add` never picks it.
        let mut next = usize::MAX;
        for part in parts.iter_mut().rev() {
            if part.sums.is_empty() {
                part.offset = next;
            }
            next = part.offset;
        }
        Self { parts }
    }
}

impl<T: Copy + std::ops::AddAssign, const N: usize> Window<'_, T, N> {
    /// Adds `share` to particle `i`'s sums: in the last part that starts
    /// at or before it (counted, not searched, so that there is no branch).
    #[inline(always)]
    fn add(&mut self, i: usize, share: T) {
        let k = (1..N).fold(0, |k, p| k + usize::from(i >= self.parts[p].offset));
        let part = &mut self.parts[k];
        part.sums[i - part.offset] += share;
    }
}

/// A band's fluid sums in f64, the shape of its window into the stored
/// records: its pairs' shares are summed here and added into the records
/// ([`FluidRate`], f32) once, when the band is done.
///
/// A fluid particle is written by at most four bands (two in its own layer,
/// its band and the one before, whose next row it is; two in the layer
/// before, whose rows from one before to one after it covers; `plan_bands`,
/// at least two rows a band), so its record is rounded at most four times
/// per evaluation, each time to 2^-24 of a partial sum. The buffer is one
/// band's (about 1/64 of the fluid), kept by each worker.
struct Staged;

/// What a worker of the pool needs for a band, kept for one evaluation and
/// reused by the worker's next band: the neighbour search's scratch, and
/// the staging buffer. (A buffer allocated per band, a few hundred kB and
/// so mapped afresh under the CLI's allocator policy, cost its pages'
/// faults every time: 5-8 % of the pass at 1M.)
#[derive(Default)]
struct Worker {
    scratch: Scratch<2>,
    staging: Vec<F64x4>,
}

/// One [`Worker`] per thread of the pool, and one for a caller outside it.
struct Workers(Vec<Mutex<Worker>>);

impl Workers {
    /// None allocated yet.
    fn new() -> Self {
        let slots = rayon::current_num_threads() + 1;
        Self((0..slots).map(|_| Mutex::default()).collect())
    }

    /// Runs `f` with this worker's state (never contended: a worker runs
    /// one band at a time, and `f` starts no parallel work).
    fn with<R>(&self, f: impl FnOnce(&mut Worker) -> R) -> R {
        let outside = self.0.len() - 1;
        let slot = rayon::current_thread_index().map_or(outside, |i| i.min(outside));
        let mut worker = self.0[slot].lock().unwrap_or_else(PoisonError::into_inner);
        f(&mut worker)
    }
}

impl Staged {
    /// A zeroed f64 window over `buffer` with `stored`'s parts.
    fn zeroed_like<'s>(
        stored: &Window<'_, FluidRate, 2>,
        buffer: &'s mut Vec<F64x4>,
    ) -> Window<'s, F64x4, 2> {
        let len = stored.parts.iter().map(|p| p.sums.len()).sum();
        buffer.clear();
        buffer.resize(len, F64x4::default());
        let mut rest = &mut buffer[..];
        let parts = stored.parts.each_ref().map(|p| {
            let (sums, tail) = std::mem::take(&mut rest).split_at_mut(p.sums.len());
            rest = tail;
            Part {
                offset: p.offset,
                sums,
            }
        });
        Window { parts }
    }
}

impl Window<'_, F64x4, 2> {
    /// Adds these sums into `stored`, the window they were staged for.
    fn add_into(&self, stored: &mut Window<'_, FluidRate, 2>) {
        for (from, to) in self.parts.iter().zip(&mut stored.parts) {
            debug_assert_eq!((from.offset, from.sums.len()), (to.offset, to.sums.len()));
            for (share, record) in from.sums.iter().zip(to.sums.iter_mut()) {
                record.add(share);
            }
        }
    }
}

/// The pairs of the fluid particles of occupied cell `cell`: with the
/// fluid after each in the forward half of the cell's block (both sides'
/// shares), and with the walls of the whole block (the fluid's share),
/// into `window`; their interactions (a fluid pair counts for both
/// particles) and power into `found`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn cell_pairs<K: SmoothingKernel, const VOLUME: bool>(
    sets: &PairSets<'_, K>,
    diffusion: Option<&DensityDiffusion>,
    terms: &MomentumTerms,
    down: &Vec3,
    cell: usize,
    scratch: &mut Scratch<2>,
    sums: &mut BandSums<'_>,
    found: &mut FluidRatesReport,
) {
    let (f, b, grid, k) = (&sets.fluid, &sets.boundary, sets.grid, &sets.kernel);
    let s2 = sets.support2();
    let own = grid.fluid_cells.particles(cell);
    scratch.enter(
        cell,
        || bounding_box(&f.pos[own.clone()]),
        [
            (grid.fluid_forward[cell].list(), f.pos),
            (grid.fluid_boundary(cell), b.pos),
        ],
        s2,
    );
    let Scratch {
        batch,
        candidates: [fluid, walls],
        ..
    } = scratch;
    // The cell's own particles are the first candidates, in order, so
    // particle number `n` in the cell is candidate `n`.
    for (n, a) in own.enumerate() {
        let me = ParticleA {
            kernel: k,
            terms,
            down,
            pos: &f.pos[a],
            vel: f.vel(a),
            mass: f.mass(a),
            state: Particle {
                rho: f.rho(a),
                p_over_rho2: f.p_over_rho2(a),
            },
        };
        let mut lanes = RateLanes::default();
        // The artificial stress is chosen once per particle, not per pair:
        // without it the pair loop is compiled without its code.
        let (out, volume) = (&mut sums.fluid, &mut sums.volume);
        macro_rules! fluid_batches {
            ($tension:literal) => {
                for_each_batch(me.pos, fluid, n + 1, s2, batch, |batch, len| {
                    let sums = (&mut *out, &mut *volume);
                    me.fluid_pairs::<$tension, VOLUME>(
                        batch, len, fluid, f, diffusion, &mut lanes, sums,
                    )
                })
            };
        }
        found.interactions += 2 * if me.terms.tension.is_some() {
            fluid_batches!(true)
        } else {
            fluid_batches!(false)
        };
        found.interactions += for_each_batch(me.pos, walls, 0, s2, batch, |batch, len| {
            me.wall_pairs::<VOLUME>(batch, len, walls, b, &mut lanes, &mut sums.walls)
        });
        // a's own sums, and gravity with them (once per particle).
        let (acc, g) = (&lanes.acc, &terms.gravity);
        let record = [
            lanes.drho.sum(),
            acc.x.sum() + g.x,
            acc.y.sum() + g.y,
            acc.z.sum() + g.z,
        ];
        sums.fluid.add(a, F64x4(record));
        if let (true, Some(volume)) = (VOLUME, &mut sums.volume) {
            // The particle's own W(0), in space and in the plane.
            let own = me.mass / me.state.rho * k.w(0.0);
            let (depth, wall) = (lanes.depth.sum(), lanes.wall_volume.sum());
            let plane = k.plane_over_space();
            let record = [lanes.volume.sum() + own, depth + plane * own, wall, 0.0];
            volume.add(a, F64x4(record));
        }
        let power = &mut found.power;
        power.pressure -= me.mass * lanes.power.pressure.sum();
        power.viscous += me.mass * lanes.power.viscous.sum();
    }
}

/// The fluid particle a whose pairs are evaluated, and the run's constants.
struct ParticleA<'a, K> {
    kernel: &'a K,
    terms: &'a MomentumTerms,
    /// The unit vector along gravity (the plane sums' vertical).
    down: &'a Vec3,
    pos: &'a Vec3,
    vel: Vec3,
    mass: f64,
    state: Particle,
}

/// One particle's shares summed lane by lane (see [`crate::neighbour_batch`]),
/// and the power of its pairs' forces.
///
/// Only the fluid's total power is wanted, and a pair's forces on its two
/// particles are equal and opposite (m_a a_a = -m_b a_b, for either
/// part), so the pair's power is m_a a_a . v_ab: with the factors of
/// r_ab, m_a times the factor times v_ab . r_ab, summed here without m_a
/// (multiplied in once per particle). For a wall pair v_ab = v_a, so the
/// same is the power of the wall's force on a.
struct RateLanes {
    drho: F64x4,
    acc: Vector3<F64x4>,
    power: ForcePower<F64x4>,
    /// sum_b V_b W_ab over fluid and walls, sum_b V_b W_2D(r_ab horizontal)
    /// over the fluid, and sum_w V_w W_aw over the walls
    /// ([`SurfaceSums`]; only when the pass is asked for them).
    volume: F64x4,
    depth: F64x4,
    wall_volume: F64x4,
}

impl Default for RateLanes {
    fn default() -> Self {
        Self {
            drho: F64x4::default(),
            acc: Vector3::zeros(),
            power: ForcePower::default(),
            volume: F64x4::default(),
            depth: F64x4::default(),
            wall_volume: F64x4::default(),
        }
    }
}

impl RateLanes {
    /// Adds four pairs' shares: their d rho_a / dt and their accelerations,
    /// from the factors of r_ab of the pressure and viscous parts
    /// (`MomentumTerms::pair_factors`), and their power (`v_ab . r_ab`).
    #[inline(always)]
    fn add(
        &mut self,
        drho: F64x4,
        rab: &Vector3<F64x4>,
        (pressure, viscous): (F64x4, F64x4),
        vab_dot_rab: F64x4,
    ) {
        self.drho += drho;
        self.acc += rab * (viscous - pressure);
        self.power.pressure += pressure * vab_dot_rab;
        self.power.viscous += viscous * vab_dot_rab;
    }
}

impl<K: SmoothingKernel> ParticleA<'_, K> {
    /// The batch's fluid neighbours b (entries `0..len`) and a: a's shares
    /// of continuity (with diffusion) and momentum into `lanes`, each b's
    /// into `window`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn fluid_pairs<const TENSION: bool, const VOLUME: bool>(
        &self,
        batch: &NeighbourBatch,
        len: usize,
        candidates: &Candidates,
        f: &SetView<'_>,
        diffusion: Option<&DensityDiffusion>,
        lanes: &mut RateLanes,
        (window, volume): (&mut Window<'_, F64x4, 2>, &mut Option<Window<'_, F64x4, 2>>),
    ) {
        let (a, pa, va) = (self.state.splat(), splat3(self.pos), splat3(&self.vel));
        let mu = F64x4::splat(self.terms.viscous_coefficient);
        let mass_a = F64x4::splat(self.mass);
        // The kernel sums' constants, once per particle a.
        let (down, plane) = (
            splat3(self.down),
            F64x4::splat(self.kernel.plane_over_space()),
        );
        let volume_a = mass_a / a.rho;
        batch.for_each_group(len, candidates, f, &pa, |f, g| {
            let (rab, r2, j) = (g.rab, g.r2, g.j);
            let vab = va - lanes_of3(f.vel, j);
            let vr = vab.dot(&rab);
            let r = r2.sqrt();
            let grad = self.kernel.grad_factor(r);
            let (rho, p_over_rho2) = f.density.lanes(j);
            let other = Neighbour {
                mass: lanes_of(f.mass, j) * g.present,
                rho,
                p_over_rho2,
            };
            let stress = match &self.terms.tension {
                Some(t) if TENSION => {
                    Some(t.stress(a.p_over_rho2, other.p_over_rho2, self.kernel.w_lanes(r)))
                }
                _ => None,
            };
            // Lanes past the end: zero for a (the mask on b's mass), not
            // written for b (below).
            let mut drho_a = continuity::pair_rate(other.mass, &vab, &rab, grad);
            let mut drho_b = continuity::pair_rate(mass_a, &vab, &rab, grad);
            if let Some(d) = diffusion {
                let (ab, ba) = d.pair_both(a.rho, other.rho, mass_a, other.mass, &rab, r2, grad);
                drho_a += ab;
                drho_b += ba;
            }
            let (for_a, (pressure_b, viscous_b)) =
                (self.terms).pair_factors_both(a, mass_a, other, r2, grad, vr, mu, stress);
            lanes.add(drho_a, &rab, for_a, vr);
            // b's acceleration: (viscous_b - pressure_b) r_ba.
            let acc_b = rab * (pressure_b - viscous_b);
            // Lanes to records: (d rho_b / dt, d v_b / dt) of each b.
            let shares: [F64x4; 4] = std::array::from_fn(|l| {
                F64x4([drho_b.0[l], acc_b.x.0[l], acc_b.y.0[l], acc_b.z.0[l]])
            });
            for l in 0..g.valid {
                window.add(j[l], shares[l]);
            }
            if let (true, Some(volume)) = (VOLUME, volume.as_mut()) {
                let w = self.kernel.w_lanes(r);
                // The horizontal distance: r_ab less its vertical part.
                let vertical = rab.dot(&down);
                let across = (r2 - vertical * vertical).max(F64x4::splat(0.0)).sqrt();
                let w_plane = self.kernel.w_lanes(across) * plane;
                let volume_b = other.mass / other.rho;
                lanes.volume += volume_b * w;
                lanes.depth += volume_b * w_plane;
                let (share_b, plane_b) = (volume_a * w, volume_a * w_plane);
                let shares = share_b.0.iter().zip(&plane_b.0);
                for (&j, (&share, &plane)) in j.iter().zip(shares).take(g.valid) {
                    volume.add(j, F64x4([share, plane, 0.0, 0.0]));
                }
            }
        });
    }

    /// The batch's boundary neighbours' shares of a's continuity and
    /// momentum, entries `0..len` (boundary particles are at rest:
    /// v_ab = v_a; no diffusion), and a's share of each one's continuity
    /// (eq. 3 for the wall: m_a v_wa . grad_w W_wa, the same product) into
    /// `window`.
    #[inline(always)]
    fn wall_pairs<const VOLUME: bool>(
        &self,
        batch: &NeighbourBatch,
        len: usize,
        candidates: &Candidates,
        w: &SetView<'_>,
        lanes: &mut RateLanes,
        window: &mut Window<'_, f64, 3>,
    ) {
        let (a, pa, va) = (self.state.splat(), splat3(self.pos), splat3(&self.vel));
        let mu = F64x4::splat(self.terms.wall_viscous_coefficient);
        let mass_a = F64x4::splat(self.mass);
        batch.for_each_group(len, candidates, w, &pa, |w, g| {
            let (rab, r2, j) = (g.rab, g.r2, g.j);
            let r = r2.sqrt();
            let grad = self.kernel.grad_factor(r);
            let (rho, p_over_rho2) = w.density.lanes(j);
            let wall = Neighbour {
                mass: lanes_of(w.mass, j) * g.present,
                rho,
                p_over_rho2,
            };
            let vr = va.dot(&rab);
            let drho = continuity::pair_rate(wall.mass, &va, &rab, grad);
            let factors = self.terms.pair_factors(a, wall, r2, grad, vr, mu);
            lanes.add(drho, &rab, factors, vr);
            let drho_wall = continuity::pair_rate(mass_a, &va, &rab, grad);
            for (&j, &rate) in j.iter().zip(&drho_wall.0).take(g.valid) {
                window.add(j, rate);
            }
            if VOLUME {
                let share = wall.mass / wall.rho * self.kernel.w_lanes(r);
                lanes.volume += share;
                lanes.wall_volume += share;
            }
        });
    }
}

/// The sums one band writes into.
struct BandSums<'a> {
    fluid: Window<'a, F64x4, 2>,
    walls: Window<'a, f64, 3>,
    /// The kernel sums of volumes, when the pass is asked for them.
    volume: Option<Window<'a, F64x4, 2>>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::equation_of_state::Tait;
    use crate::kernel::{CubicSpline, WendlandC2};
    use crate::momentum::CLEARY_XI_3D;
    use crate::neighbour_grid::tests::pseudo_random_points;
    use crate::neighbour_grid::{CellLattice, NeighbourGrid, cell_of_particle, for_each_neighbour};
    use crate::predicted_state::{Densities, PredictedDensity, Vec3f, store_velocity};

    /// The batched, four-lane pass gives the rates of a plain pair-by-pair
    /// sum (to the rounding of a different order of summation), and counts
    /// the same pairs, for both kernels, with and without diffusion, for a
    /// disordered block of moving fluid against a slab of wall particles.
    #[test]
    fn the_batched_pass_is_the_pair_by_pair_sum() {
        let (dx, h) = (0.02, 0.026);
        let extent = Vec3::new(0.3, 0.2, 0.2);
        let fluid_pos = pseudo_random_points(6000, 5, extent);
        let walls: Vec<Vec3> = pseudo_random_points(3000, 6, Vec3::new(0.3, 0.2, 0.03))
            .into_iter()
            .map(|p| p - Vec3::new(0.0, 0.0, 0.03))
            .collect();
        let lattice = CellLattice::new(Vec3::repeat(-0.1), Vec3::repeat(0.4), 2.0 * h);
        let (mut grid, wall_order) = NeighbourGrid::new(lattice, &walls);
        let walls: Vec<Vec3> = wall_order.iter().map(|&i| walls[i as usize]).collect();
        let order = grid.update_fluid(&fluid_pos);
        let pos: Vec<Vec3> = order.iter().map(|&i| fluid_pos[i as usize]).collect();
        let wave = |p: &Vec3, k: f64| (k * p.x).sin() + (0.7 * k * p.y + p.z).cos();
        let vel: Vec<Vec3f> = pos
            .iter()
            .map(|p| Vec3::new(wave(p, 20.0), wave(p, 13.0), 0.5 * wave(p, 31.0)))
            .map(|v| store_velocity(&v))
            .collect();
        let eos = Tait::new(1000.0, 20.0, 7);
        let stored = |rho: f64| PredictedDensity::new(rho, 1000.0, eos.pressure(rho) / (rho * rho));
        let rho: Vec<_> = pos
            .iter()
            .map(|p| stored(1000.0 + 5.0 * wave(p, 17.0)))
            .collect();
        let mass = vec![(1000.0 * dx * dx * dx) as f32; pos.len()];
        let wall_rho: Vec<_> = walls
            .iter()
            .map(|p| stored(1001.0 + wave(p, 11.0)))
            .collect();
        let wall_mass = vec![(1000.0 * dx * dx * dx) as f32; walls.len()];
        let view = |pos, vel, stored, mass| SetView {
            pos,
            vel,
            mass,
            density: Densities {
                stored,
                rho0: 1000.0,
            },
        };
        let fluid = view(&pos, &vel, &rho, &mass);
        let boundary = view(&walls, &[], &wall_rho, &wall_mass);
        let gravity = Vec3::new(0.0, 0.0, -9.81);
        let terms = MomentumTerms::new(gravity, 1e-3, CLEARY_XI_3D, 0.01 * h * h, 0.5);
        let diffusion = DensityDiffusion::new(0.1, h, &eos, gravity, terms.eta2);
        for with_diffusion in [false, true] {
            let d = with_diffusion.then_some(&diffusion);
            let grid = &grid;
            let cubic = PairSets {
                kernel: CubicSpline::new(h),
                grid,
                fluid,
                boundary,
            };
            compare(&cubic, d, &terms);
            let wendland = PairSets {
                kernel: WendlandC2::new(h),
                grid,
                fluid,
                boundary,
            };
            compare(&wendland, d, &terms);
        }
    }

    /// Every fluid cell is in one band; a band writes into every fluid
    /// particle of its cells' forward blocks and every wall particle of
    /// their whole blocks (so none outside its window); the bands of one
    /// phase write into disjoint particles of either set; and the schedule
    /// orders exactly the bands that share a particle. Fluid in two lumps with empty layers between,
    /// walls all round, and lattices with one row and with many.
    #[test]
    fn the_schedule_orders_the_bands_that_share_particles() {
        for (extent, dims) in [
            (Vec3::new(0.5, 0.4, 0.3), Vec3::new(1.0, 0.5, 0.4)),
            (Vec3::new(0.6, 0.04, 0.1), Vec3::new(1.0, 0.05, 0.2)),
        ] {
            let mut pos = pseudo_random_points(4000, 3, extent);
            pos.extend(
                pseudo_random_points(500, 4, extent * 0.3)
                    .into_iter()
                    .map(|p| p + Vec3::new(0.8, 0.0, 0.0)),
            );
            let walls = pseudo_random_points(6000, 5, dims);
            let lattice = CellLattice::new(Vec3::zeros(), dims, 0.05);
            let (mut grid, _) = NeighbourGrid::new(lattice, &walls);
            grid.update_fluid(&pos);
            let bands = plan_bands(&grid);
            let cells = &grid.fluid_cells;
            let mut seen = vec![0; cells.cell_count()];
            for band in &bands {
                for u in band.cells.clone() {
                    seen[u] += 1;
                    for i in grid.fluid_forward[u].iter().flatten() {
                        assert!(band.fluid.iter().any(|w| w.contains(&i)), "{i} from {u}");
                    }
                    for i in grid.fluid_boundary(u).iter().flatten() {
                        assert!(
                            band.walls.iter().any(|w| w.contains(&i)),
                            "wall {i} from {u}"
                        );
                    }
                }
            }
            assert!(seen.iter().all(|&n| n == 1));
            // At most four bands write into each fluid particle: its record
            // is rounded at most four times per evaluation (`Staged`).
            let mut writers = vec![0; pos.len()];
            for band in &bands {
                for i in band.fluid.iter().flat_map(|w| w.clone()) {
                    writers[i] += 1;
                }
            }
            let most = writers.iter().max().copied();
            assert!(most <= Some(4), "{most:?} bands write into one particle");
            for phase in 0..PHASES {
                let (mut fluid, mut wall) =
                    (vec![usize::MAX; pos.len()], vec![usize::MAX; walls.len()]);
                for (k, band) in bands.iter().enumerate().filter(|(_, b)| b.phase == phase) {
                    for (owner, writes) in
                        [(&mut fluid, &band.fluid[..]), (&mut wall, &band.walls[..])]
                    {
                        for i in writes.iter().flat_map(|w| w.clone()) {
                            assert!(
                                owner[i] == usize::MAX || owner[i] == k,
                                "phase {phase}: {i}"
                            );
                            owner[i] = k;
                        }
                    }
                }
            }
            // Every two bands that share a particle are ordered, the later
            // waiting for the earlier (so never run at once, and add in
            // band order), whatever their layers; and the bands come phase
            // by phase.
            let schedule = schedule(&bands);
            for (k, band) in bands.iter().enumerate() {
                for (j, earlier) in bands[..k].iter().enumerate() {
                    let shares = (band.fluid.iter().flat_map(|r| r.clone()))
                        .any(|i| earlier.fluid.iter().any(|r| r.contains(&i)))
                        || (band.walls.iter().flat_map(|r| r.clone()))
                            .any(|i| earlier.walls.iter().any(|r| r.contains(&i)));
                    assert_eq!(schedule.waits_for(k, j), shares, "band {k} and band {j}");
                }
            }
            assert!(bands.windows(2).all(|w| w[0].phase <= w[1].phase));
            assert!(bands.len() > 8, "{} bands", bands.len());
        }
    }

    /// The walls' density rates the fluid pass sums are those of the walls'
    /// own pass over their fluid neighbours (`boundary_density_rate`), to
    /// rounding, and zero off the active boundary.
    fn compare_wall_rates<K: SmoothingKernel>(sets: &PairSets<'_, K>, summed: &[f64]) {
        let own = continuity::boundary_density_rate(sets);
        let active = &sets.grid.active_boundary;
        let scale = own.iter().fold(0.0f64, |m, r| m.max(r.abs()));
        assert!(scale > 0.0);
        for (k, &i) in active.iter().enumerate() {
            let error = (summed[i as usize] - own[k]).abs() / scale;
            assert!(
                error < 1e-13,
                "wall {i}: {} against {}",
                summed[i as usize],
                own[k]
            );
        }
        let rated: f64 = active.iter().map(|&i| summed[i as usize].abs()).sum();
        let all: f64 = summed.iter().map(|r| r.abs()).sum();
        assert_eq!(rated, all, "a rate off the active boundary");
    }

    /// Asked for the kernel sums ([`SurfaceSums`]: volumes over fluid and
    /// walls, the plane sum over the fluid, volumes over the walls), the
    /// pass gives those of the plain sum over each particle's whole block
    /// ([`crate::free_surface::plain_surface_sums`]), to rounding, and
    /// the same rates bit for bit.
    fn compare_surface_sums<K: SmoothingKernel>(
        sets: &PairSets<'_, K>,
        diffusion: Option<&DensityDiffusion>,
        terms: &MomentumTerms,
        (drho, acc): (&[f64], &[Vec3]),
    ) {
        let (f, b) = (&sets.fluid, &sets.boundary);
        let n = f.pos.len();
        let mut sums = vec![F64x4([f64::NAN; 4]); n];
        let mut rates = Vec::new();
        let mut drho_boundary = vec![0.0; b.pos.len()];
        let out = FluidRatesOut {
            rates: &mut rates,
            drho_boundary: &mut drho_boundary,
            surface_sums: Some(&mut sums),
        };
        fluid_rates(sets, diffusion, terms, out);
        let (drho2, acc2) = split_rates(&rates);
        assert_eq!(drho, &drho2[..]);
        assert_eq!(acc, &acc2[..]);
        let volume: Vec<f64> = (0..n).map(|i| f.mass(i) / f.rho(i)).collect();
        let down = terms.gravity.normalize();
        let plain = crate::free_surface::plain_surface_sums(
            &sets.kernel,
            sets.grid,
            f.pos,
            &volume,
            b.pos,
            |w| b.mass(w) / b.rho(w),
            &down,
        );
        let (mut inner, mut outer, mut on_walls) = (0, 0, 0);
        for (i, (s, p)) in sums.iter().zip(&plain).enumerate() {
            for lane in [SurfaceSums::VOLUME, SurfaceSums::DEPTH, SurfaceSums::WALL] {
                let (s, p) = (s.0[lane], p[lane]);
                assert!(
                    (s - p).abs() < 1e-12,
                    "particle {i}, sum {lane}: {s} against {p}"
                );
            }
            assert_eq!(s.0[3], 0.0);
            if p[0] > 0.9 {
                inner += 1;
            } else {
                outer += 1;
            }
            on_walls += usize::from(p[2] > 0.0);
        }
        // Every kind is there.
        assert!(
            inner > 0 && outer > 0 && on_walls > 0,
            "{inner} / {outer} / {on_walls}"
        );
    }

    /// The records' d rho / dt and d v / dt as two arrays.
    fn split_rates(rates: &[FluidRate]) -> (Vec<f64>, Vec<Vec3>) {
        let drho = rates.iter().map(FluidRate::drho).collect();
        let acc = rates.iter().map(FluidRate::acc).collect();
        (drho, acc)
    }

    fn compare<K: SmoothingKernel>(
        sets: &PairSets<'_, K>,
        diffusion: Option<&DensityDiffusion>,
        terms: &MomentumTerms,
    ) {
        let n = sets.fluid.pos.len();
        let mut rates = Vec::new();
        let mut drho_boundary = vec![0.0; sets.boundary.pos.len()];
        let out = FluidRatesOut {
            rates: &mut rates,
            drho_boundary: &mut drho_boundary,
            surface_sums: None,
        };
        let found = fluid_rates(sets, diffusion, terms, out);
        let (drho, acc) = split_rates(&rates);
        compare_wall_rates(sets, &drho_boundary);
        compare_surface_sums(sets, diffusion, terms, (&drho, &acc));
        // The power's sum and its scale.
        let (mut power, mut power_scale) = ([0.0; 2], [0.0; 2]);
        let (f, b, k, s2) = (&sets.fluid, &sets.boundary, &sets.kernel, sets.support2());
        let (mut expected_pairs, mut worst) = (0, [0.0f64; 2]);
        let grid = sets.grid;
        let cell_of = cell_of_particle(&grid.fluid_cells);
        for a in 0..n {
            let cell = cell_of[a] as usize;
            let block = (grid.fluid_cells)
                .block(&grid.lattice, grid.fluid_cells.coords(&grid.lattice, cell));
            let (pa, va) = (&f.pos[a], &f.vel(a));
            let (mut rate, mut force) = (0.0, Vec3::zeros());
            // The sums' scales: what rounding is relative to.
            let (mut rate_scale, mut force_scale) = (0.0, 0.0);
            let me = Particle {
                rho: f.rho(a),
                p_over_rho2: f.p_over_rho2(a),
            };
            let mut pair = |j: usize, set: &SetView<'_>, rab: Vec3, r2: f64, wall: bool| {
                let grad = k.grad_factor(r2.sqrt());
                let vab = if wall { *va } else { va - set.vel(j) };
                let mut term = continuity::pair_rate(set.mass(j), &vab, &rab, grad);
                if let (Some(d), false) = (diffusion, wall) {
                    term += d.pair(me.rho, set.rho(j), set.mass(j), &rab, r2, grad);
                }
                rate += term;
                rate_scale += term.abs();
                let other = Neighbour {
                    mass: set.mass(j),
                    rho: set.rho(j),
                    p_over_rho2: set.p_over_rho2(j),
                };
                let mu = if wall {
                    terms.wall_viscous_coefficient
                } else {
                    terms.viscous_coefficient
                };
                let (p, v) = terms.pair_factors(me, other, r2, grad, vab.dot(&rab), mu);
                force += rab * (v - p);
                force_scale += (rab * (v - p)).norm();
                let m_v = f.mass(a) * va;
                for (k, term) in [m_v.dot(&(-rab * p)), m_v.dot(&(rab * v))]
                    .into_iter()
                    .enumerate()
                {
                    power[k] += term;
                    power_scale[k] += term.abs();
                }
            };
            for_each_neighbour(block.list(), pa, f.pos, s2, |j, rab, r2| {
                if j != a {
                    pair(j, f, rab, r2, false);
                    expected_pairs += 1;
                }
            });
            for_each_neighbour(
                sets.grid.fluid_boundary(cell),
                pa,
                b.pos,
                s2,
                |j, rab, r2| {
                    pair(j, b, rab, r2, true);
                    expected_pairs += 1;
                },
            );
            let force = force + terms.gravity;
            // Gravity is summed with a's own shares, in the record.
            let force_scale = force_scale + terms.gravity.norm();
            worst[0] = worst[0].max((drho[a] - rate).abs() / rate_scale);
            worst[1] = worst[1].max((acc[a] - force).norm() / force_scale);
        }
        assert_eq!(found.interactions, expected_pairs);
        assert!(expected_pairs > 100 * n as u64, "{expected_pairs} pairs");
        // The f64 sums differ by the rounding of a hundred-odd terms in
        // another order (1.7e-15 and 1.2e-15 measured when the records were
        // f64); each record is then rounded to f32 at most four times
        // (`Staged`), each time by at most 2^-24 of a partial sum, which the
        // sum of the terms' magnitudes bounds: lane by lane for d v / dt, so
        // sqrt(3) times that for its norm. Measured 1.0-1.5e-7 and
        // 4.8-6.4e-8, against bounds of 2.4e-7 and 4.1e-7.
        let f32_rounding = 4.0 * f32::EPSILON as f64 / 2.0;
        let bound = [f32_rounding + 1e-14, 3f64.sqrt() * f32_rounding + 1e-14];
        assert!(worst[0] < bound[0] && worst[1] < bound[1], "{worst:?}");
        // The total power: rounding of some million terms.
        let got = [found.power.pressure, found.power.viscous];
        for k in 0..2 {
            let error = (got[k] - power[k]).abs() / power_scale[k];
            assert!(
                error < 1e-13,
                "power {k}: {} against {} ({error:e})",
                got[k],
                power[k]
            );
        }
    }
}
