//! Particle storage: structure of arrays, fluid and boundary kept apart.
//!
//! Positions are f64 (`nalgebra::Vector3<f64>`), so a 5 m particle 15 km
//! from the origin still resolves sub-micrometre increments. The fluid's
//! velocities, densities and masses are stored in f32 (densities as their
//! deviation from rho0) and read back as f64: 48 bytes per fluid particle
//! instead of 68. The arithmetic stays f64; what the rounding costs is in
//! [`crate::predicted_state`] and the README (Performance).

use crate::awake_pool;
use crate::predicted_state::{Vec3f, load_velocity, store_velocity};
use nalgebra::Vector3;

pub type Vec3 = Vector3<f64>;

/// Moving fluid particles. Every array has the same length; `id` is stable
/// across the cell sorting that reorders the others each step (32 bits: the
/// cell sort's permutation already limits a run to 2^32 particles).
///
/// Velocities, densities and masses are stored in f32: read them as f64
/// through [`FluidParticles::vel_at`], [`FluidParticles::rho_at`] and
/// [`FluidParticles::mass_at`]. A density is kept as its deviation from
/// `rho0`, the reference density it was built with: near 1000 kg/m^3 an
/// f32 density would resolve only 6e-5 kg/m^3, its deviation about 60
/// times finer.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct FluidParticles {
    pub id: Vec<u32>,
    pub pos: Vec<Vec3>,
    pub vel: Vec<Vec3f>,
    /// rho - rho0 [kg/m^3].
    pub rho_deviation: Vec<f32>,
    pub mass: Vec<f32>,
    /// The reference density the deviations are from [kg/m^3].
    pub rho0: f64,
}

impl FluidParticles {
    /// No particles yet; densities will be kept as deviations from `rho0`
    /// (the equation of state's reference density keeps them finest).
    pub fn new(rho0: f64) -> Self {
        Self {
            id: Vec::new(),
            pos: Vec::new(),
            vel: Vec::new(),
            rho_deviation: Vec::new(),
            mass: Vec::new(),
            rho0,
        }
    }

    /// No particles, with this set's reference density.
    pub fn empty_like(&self) -> Self {
        Self::new(self.rho0)
    }

    pub fn len(&self) -> usize {
        self.pos.len()
    }
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Velocity of particle `i`.
    #[inline(always)]
    pub fn vel_at(&self, i: usize) -> Vec3 {
        load_velocity(&self.vel[i])
    }
    /// Density of particle `i`.
    #[inline(always)]
    pub fn rho_at(&self, i: usize) -> f64 {
        self.rho0 + self.rho_deviation[i] as f64
    }
    /// Mass of particle `i`.
    #[inline(always)]
    pub fn mass_at(&self, i: usize) -> f64 {
        self.mass[i] as f64
    }
    /// Sets the velocity of particle `i` (rounded to f32).
    #[inline(always)]
    pub fn set_vel(&mut self, i: usize, v: &Vec3) {
        self.vel[i] = store_velocity(v);
    }
    /// Sets the density of particle `i` (its deviation rounded to f32).
    #[inline(always)]
    pub fn set_rho(&mut self, i: usize, rho: f64) {
        self.rho_deviation[i] = self.store_rho(rho);
    }
    /// The stored form of density `rho`.
    #[inline(always)]
    pub fn store_rho(&self, rho: f64) -> f32 {
        (rho - self.rho0) as f32
    }

    /// Every particle's density, in order.
    pub fn densities(&self) -> Vec<f64> {
        (0..self.len()).map(|i| self.rho_at(i)).collect()
    }

    /// Keeps the densities as deviations from `rho0` instead (to f32
    /// rounding of the new deviations).
    pub fn rebase(&mut self, rho0: f64) {
        if rho0 == self.rho0 {
            return;
        }
        let old = self.rho0;
        for d in &mut self.rho_deviation {
            *d = (old + *d as f64 - rho0) as f32;
        }
        self.rho0 = rho0;
    }

    /// Gives back the room its arrays were grown with (up to twice the
    /// particles, built by [`FluidParticles::push`]): the simulation holds
    /// its particles for the whole run.
    pub fn shrink_to_fit(&mut self) {
        self.id.shrink_to_fit();
        self.pos.shrink_to_fit();
        self.vel.shrink_to_fit();
        self.rho_deviation.shrink_to_fit();
        self.mass.shrink_to_fit();
    }

    /// Adds one particle.
    pub fn push(&mut self, id: u32, pos: Vec3, vel: &Vec3, rho: f64, mass: f64) {
        self.id.push(id);
        self.pos.push(pos);
        self.vel.push(store_velocity(vel));
        self.rho_deviation.push(self.store_rho(rho));
        self.mass.push(mass as f32);
    }

    /// Adds particles at rest with density `rho` and mass `rho dx^3`, the mass that
    /// fills the lattice volume at that density.
    pub fn push_lattice(&mut self, positions: &[Vec3], dx: f64, rho: impl Fn(&Vec3) -> f64) {
        self.push_with_volume(positions, dx * dx * dx, rho);
    }

    /// Adds particles at rest, each standing for `volume` (a lattice cell,
    /// which need not be a cube) at density `rho`.
    pub fn push_with_volume(
        &mut self,
        positions: &[Vec3],
        volume: f64,
        rho: impl Fn(&Vec3) -> f64,
    ) {
        for p in positions {
            let r = rho(p);
            let id = u32::try_from(self.pos.len()).expect("fewer than 2^32 fluid particles");
            self.push(id, *p, &Vec3::zeros(), r, r * volume);
        }
    }

    /// Reorders every array by `order` (new index i takes old index order[i]):
    /// the positions and velocities in place, one bit of `marks` per
    /// particle marking those done, and beside them (on another thread where
    /// the pool has one: the in-place reordering is serial) the other arrays
    /// through `buffer`, after which `also(buffer)` runs there, for the
    /// caller's own arrays. `buffer` and `marks` are free at the time and at
    /// least as long as the fluid and a 32nd of it (the caller's, reused
    /// step after step, so that reordering allocates nothing). Returns what
    /// `also` returns.
    pub(crate) fn permute<R: Send>(
        &mut self,
        order: &[u32],
        buffer: &mut [u64],
        marks: &mut [u32],
        also: impl FnOnce(&mut [u64]) -> R + Send,
    ) -> R {
        let (pos, vel) = (&mut self.pos, &mut self.vel);
        let (id, rho, mass) = (&mut self.id, &mut self.rho_deviation, &mut self.mass);
        let (_, also) = awake_pool::join(
            || permute_pairs_in_place(pos, vel, order, marks),
            || {
                gather_through(id, order, buffer);
                gather_through(rho, order, buffer);
                gather_through(mass, order, buffer);
                also(buffer)
            },
        );
        also
    }

    /// Moves every particle of `other` to the end.
    pub(crate) fn append(&mut self, mut other: FluidParticles) {
        other.rebase(self.rho0);
        self.id.append(&mut other.id);
        self.pos.append(&mut other.pos);
        self.vel.append(&mut other.vel);
        self.rho_deviation.append(&mut other.rho_deviation);
        self.mass.append(&mut other.mass);
    }

    /// Keeps the particles for which `keep` is true, in order.
    pub(crate) fn retain(&mut self, keep: &[bool]) {
        fn filter<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = keep.iter();
            v.retain(|_| *k.next().unwrap());
        }
        filter(&mut self.id, keep);
        filter(&mut self.pos, keep);
        filter(&mut self.vel, keep);
        filter(&mut self.rho_deviation, keep);
        filter(&mut self.mass, keep);
    }
}

/// Below this many particles a gather runs on one thread: it is a copy of
/// a few hundred kilobytes, shorter than waking the other threads for it.
pub(crate) const PARALLEL_GATHER_MIN: usize = 1 << 15;

/// Reorders `v` by `order` (new index i takes old index order[i]) through
/// `buffer`, a free array at least as long (taken as elements of 8 bytes or
/// fewer: f64, f32, u32), copied back: no array is allocated.
pub(crate) fn gather_through<T: bytemuck::Pod + Send + Sync>(
    v: &mut [T],
    order: &[u32],
    buffer: &mut [u64],
) {
    let out: &mut [T] = &mut bytemuck::cast_slice_mut(buffer)[..v.len()];
    gather_into(out, order, |i| v[i]);
    v.copy_from_slice(out);
}

/// `out[k] = value(order[k])`, in parallel for long arrays.
fn gather_into<T: Send>(out: &mut [T], order: &[u32], value: impl Fn(usize) -> T + Sync) {
    use rayon::prelude::*;
    if order.len() < PARALLEL_GATHER_MIN {
        for (o, &i) in out.iter_mut().zip(order) {
            *o = value(i as usize);
        }
    } else {
        out.par_iter_mut()
            .zip(order.par_iter())
            .for_each(|(o, &i)| *o = value(i as usize));
    }
}

/// Reorders `a` and `b` together by `order` (as [`gather_through`]) in
/// place, cycle by cycle, with one bit per element of `marks` to mark
/// those done: the vectors (24 and 12 bytes) need no array of their own.
/// One thread, but each element is moved once, and the cycles of a re-sort
/// are short (particles move little between two sorts).
fn permute_pairs_in_place<A: Copy, B: Copy>(
    a: &mut [A],
    b: &mut [B],
    order: &[u32],
    marks: &mut [u32],
) {
    let n = a.len();
    debug_assert!(
        b.len() == n && order.len() == n,
        "one order for both arrays"
    );
    let done = &mut marks[..n.div_ceil(32)];
    done.fill(0);
    for start in 0..n {
        if done[start / 32] >> (start % 32) & 1 == 1 {
            continue;
        }
        let held = (a[start], b[start]);
        let mut k = start;
        loop {
            done[k / 32] |= 1 << (k % 32);
            let from = order[k] as usize;
            if from == start {
                (a[k], b[k]) = held;
                break;
            }
            (a[k], b[k]) = (a[from], b[from]);
            k = from;
        }
    }
}

/// Reorders records of whole 8-byte words by `order` (as
/// [`gather_through`]) one word at a time through `buffer` (8 bytes per
/// record).
pub(crate) fn gather_records_through<R: bytemuck::Pod>(
    v: &mut [R],
    order: &[u32],
    buffer: &mut [u64],
) {
    use rayon::prelude::*;
    const { assert!(std::mem::size_of::<R>() % 8 == 0) };
    let words = std::mem::size_of::<R>() / 8;
    let out = &mut buffer[..v.len()];
    let v: &mut [u64] = bytemuck::cast_slice_mut(v);
    for word in 0..words {
        gather_into(out, order, |i| v[i * words + word]);
        if order.len() < PARALLEL_GATHER_MIN {
            for (r, &x) in v.chunks_exact_mut(words).zip(out.iter()) {
                r[word] = x;
            }
        } else {
            v.par_chunks_exact_mut(words)
                .zip(out.par_iter())
                .for_each(|(r, &x)| r[word] = x);
        }
    }
}

/// Fixed boundary particles: they never move, but their density (set by the
/// [`BoundaryModel`](crate::BoundaryModel)) gives them a pressure that pushes
/// approaching fluid back.
#[derive(Clone, Debug, Default)]
pub struct BoundaryParticles {
    pub pos: Vec<Vec3>,
    pub rho: Vec<f64>,
    /// Stored in f32, as the fluid's are.
    pub mass: Vec<f32>,
    /// From each particle to its mirror image across the wall surface, into
    /// the fluid: twice its distance to the surface along the surface's
    /// normal (mDBC's ghost node). Zero where the scene gives none; only
    /// [`BoundaryModel::ModifiedDynamic`](crate::BoundaryModel) reads it, and
    /// the simulation drops it (empty) under the other models.
    pub ghost: Vec<Vec3>,
}

impl BoundaryParticles {
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
    /// Adds boundary particles of density `rho0` and mass `rho0 dx^3`.
    pub fn push_lattice(&mut self, positions: &[Vec3], dx: f64, rho0: f64) {
        self.push_with_volume(positions, dx * dx * dx, rho0);
    }

    /// Adds boundary particles of density `rho0`, each standing for `volume`.
    pub fn push_with_volume(&mut self, positions: &[Vec3], volume: f64, rho0: f64) {
        self.push_mirrored(positions.iter().map(|p| (*p, Vec3::zeros())), volume, rho0);
    }

    /// Adds boundary particles of density `rho0`, each standing for `volume`,
    /// from (position, ghost offset) pairs (see [`BoundaryParticles::ghost`]).
    pub fn push_mirrored(
        &mut self,
        particles: impl IntoIterator<Item = (Vec3, Vec3)>,
        volume: f64,
        rho0: f64,
    ) {
        for (p, ghost) in particles {
            self.pos.push(p);
            self.rho.push(rho0);
            self.mass.push((rho0 * volume) as f32);
            self.ghost.push(ghost);
        }
    }

    pub(crate) fn permute(&mut self, order: &[u32]) {
        self.pos = order.iter().map(|&i| self.pos[i as usize]).collect();
        self.rho = order.iter().map(|&i| self.rho[i as usize]).collect();
        self.mass = order.iter().map(|&i| self.mass[i as usize]).collect();
        if !self.ghost.is_empty() {
            self.ghost = order.iter().map(|&i| self.ghost[i as usize]).collect();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fluid_rates::FluidRate;

    /// Either side of [`PARALLEL_GATHER_MIN`], one thread or several, a
    /// gather through a buffer (of values, of records, of ids) and the
    /// permutation in place (of vectors and values together) put old
    /// element `order[i]` at `i`.
    #[test]
    fn a_gather_is_the_same_on_either_side_of_the_parallel_threshold() {
        for n in [
            0,
            1,
            1000,
            PARALLEL_GATHER_MIN - 1,
            PARALLEL_GATHER_MIN,
            3 * PARALLEL_GATHER_MIN,
        ] {
            // A permutation of 0..n: a stride prime to every n here.
            let order: Vec<u32> = (0..n as u64)
                .map(|i| ((i * 65537 + 3) % n.max(1) as u64) as u32)
                .collect();
            let mut buffer = vec![u64::MAX; n + 5];
            let values: Vec<f64> = (0..n).map(|i| i as f64 * 0.5).collect();
            let mut v = values.clone();
            gather_through(&mut v, &order, &mut buffer);
            assert!(
                v.iter().zip(&order).all(|(&x, &i)| x == values[i as usize]),
                "{n}"
            );
            let records: Vec<FluidRate> = (0..n)
                .map(|i| FluidRate::new(i as f64, &Vec3::new(-(i as f64), 2.0 * i as f64, 1.0)))
                .collect();
            let mut r = records.clone();
            gather_records_through(&mut r, &order, &mut buffer);
            assert!(
                r.iter()
                    .zip(&order)
                    .all(|(x, &i)| *x == records[i as usize]),
                "{n}"
            );
            let vectors: Vec<Vec3> = (0..n)
                .map(|i| Vec3::new(i as f64, 0.25 - i as f64, 3.0 * i as f64))
                .collect();
            let mut v = vectors.clone();
            let mut w = values.clone();
            permute_pairs_in_place(&mut v, &mut w, &order, &mut vec![u32::MAX; n / 32 + 1]);
            assert!(
                (v.iter().zip(&w).zip(&order))
                    .all(|((x, y), &i)| *x == vectors[i as usize] && *y == values[i as usize]),
                "{n}"
            );
            // Ids through a buffer exactly as long.
            let ids: Vec<u32> = (0..n as u32).map(|i| u32::MAX - 3 * i).collect();
            let mut v = ids.clone();
            gather_through(&mut v, &order, &mut vec![0; n]);
            assert!(
                v.iter().zip(&order).all(|(&x, &i)| x == ids[i as usize]),
                "{n}"
            );
        }
    }
}
