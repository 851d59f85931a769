//! `cargo bench -p dambreak-sph`: the neighbour grid, the force loop (the
//! fluid's continuity, density diffusion and momentum in their one pass) and a
//! whole step on a 3D dam break (a water column in a tank, h = 1.3 dx) at
//! several sizes (the force loop up to 1,000,000 fluid particles). The
//! force loop's throughput is in interactions (pairs within the support
//! evaluated, as `summary.json` counts them), the grid's and the step's in
//! fluid particles.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dambreak_sph::density_diffusion::DensityDiffusion;
use dambreak_sph::fluid_rates::{FluidRatesOut, fluid_rates};
use dambreak_sph::interaction::{PairSets, SetView};
use dambreak_sph::kernel::CubicSpline;
use dambreak_sph::momentum::MomentumTerms;
use dambreak_sph::neighbour_grid::{CellLattice, NeighbourGrid};
use dambreak_sph::predicted_state::{Densities, PredictedDensity, Vec3f};
use dambreak_sph::*;
use std::hint::black_box;

/// Fluid particles in the column, about (the lattice is fitted).
const SIZES: &[usize] = &[10_000, 40_000, 160_000];
/// The force loop also at the top of the performance issue's range
/// (100,000 to 1,000,000 fluid particles).
const FORCE_LOOP_SIZES: &[usize] = &[10_000, 40_000, 160_000, 1_000_000];
const G: f64 = 9.81;

/// A column of about `target` particles (2 : 1 : 2 in x, y, z) in a tank
/// four columns long, walls three layers thick: fluid positions in lattice
/// order, wall positions, the spacing and the equation of state.
fn scene(target: usize) -> (Vec<Vec3>, Vec<Vec3>, f64, Tait) {
    let (a, b, c) = (0.4, 0.2, 0.4);
    let dx = (a * b * c / target as f64).cbrt();
    let fluid = setup::lattice_box(Vec3::zeros(), Vec3::new(a, b, c), dx);
    let walls = setup::tank_walls(Vec3::zeros(), Vec3::new(4.0 * a, b, 1.5 * c), dx, 3);
    let eos = Tait::new(1000.0, 10.0 * (2.0 * G * c).sqrt(), 7);
    (fluid, walls, dx, eos)
}

fn params(dx: f64, eos: Tait) -> SchemeParams {
    SchemeParams {
        kernel: KernelKind::CubicSpline,
        h: 1.3 * dx,
        eos,
        sound_speed_rule: SoundSpeedRule::Fixed,
        viscosity: 1e-3,
        artificial_viscosity: 0.01,
        xi: CLEARY_XI_3D,
        wall_viscosity_factor: 1.0,
        eta2_over_h2: 0.01,
        gravity: Vec3::new(0.0, 0.0, -G),
        density_diffusion: Some(0.1),
        boundary: BoundaryModel::Dynamic,
        time_step: TimeStepFactors::default(),
        density_band: (0.8, 1.25),
        tensile_correction: None,
        free_surface_floor: None,
        bed_friction: None,
    }
}

fn domain() -> Domain {
    Domain {
        min: Vec3::new(-0.2, -0.2, -0.2),
        max: Vec3::new(1.8, 0.4, 1.0),
    }
}

fn neighbour_grid(c: &mut Criterion) {
    let mut group = c.benchmark_group("neighbour_grid");
    group.sample_size(20);
    for &n in SIZES {
        let (fluid, walls, dx, _) = scene(n);
        let d = domain();
        let lattice = CellLattice::new(d.min, d.max, 2.6 * dx);
        let (mut grid, _) = NeighbourGrid::new(lattice, &walls);
        group.throughput(Throughput::Elements(fluid.len() as u64));
        group.bench_with_input(
            BenchmarkId::from_parameter(fluid.len()),
            &fluid,
            |bench, f| bench.iter(|| black_box(grid.update_fluid(f))),
        );
    }
    group.finish();
}

fn force_loop(c: &mut Criterion) {
    let mut group = c.benchmark_group("force_loop");
    group.sample_size(10);
    for &n in FORCE_LOOP_SIZES {
        let (fluid, walls, dx, eos) = scene(n);
        let d = domain();
        let h = 1.3 * dx;
        let lattice = CellLattice::new(d.min, d.max, 2.0 * h);
        let (mut grid, wall_order) = NeighbourGrid::new(lattice, &walls);
        let walls: Vec<Vec3> = wall_order.iter().map(|&i| walls[i as usize]).collect();
        let order = grid.update_fluid(&fluid);
        let pos: Vec<Vec3> = order.iter().map(|&i| fluid[i as usize]).collect();
        let rho: Vec<f64> = pos
            .iter()
            .map(|p| setup::hydrostatic_density(&eos, G, 0.4 - p.z))
            .collect();
        // Stored as the simulation stores its predicted state (f32).
        let stored: Vec<PredictedDensity> = (rho.iter())
            .map(|&r| PredictedDensity::new(r, 1000.0, eos.pressure(r) / (r * r)))
            .collect();
        let (vel, mass) = (
            vec![Vec3f::zeros(); pos.len()],
            vec![(1000.0 * dx.powi(3)) as f32; pos.len()],
        );
        let wall_rho = vec![PredictedDensity::new(1000.0, 1000.0, 0.0); walls.len()];
        let wall_mass = vec![(1000.0 * dx.powi(3)) as f32; walls.len()];
        let density = |stored| Densities {
            stored,
            rho0: 1000.0,
        };
        let sets = PairSets {
            kernel: CubicSpline::new(h),
            grid: &grid,
            fluid: SetView {
                pos: &pos,
                vel: &vel,
                mass: &mass,
                density: density(&stored),
            },
            boundary: SetView {
                pos: &walls,
                vel: &[],
                mass: &wall_mass,
                density: density(&wall_rho),
            },
        };
        let terms = MomentumTerms::new(
            Vec3::new(0.0, 0.0, -G),
            1e-3,
            CLEARY_XI_3D,
            0.01 * h * h,
            1.0,
        );
        let diffusion = DensityDiffusion::new(0.1, h, &eos, terms.gravity, terms.eta2);
        let mut rates = Vec::new();
        let mut drho_boundary = vec![0.0; walls.len()];
        let mut surface_sums = Vec::new();
        // Without and with the kernel sums that the free-surface floor and
        // bed friction need (`FluidRatesOut::surface_sums`).
        for (name, with_sums) in [("plain", false), ("surface_sums", true)] {
            let mut pass = || {
                // As a step does: the active walls' rates back to zero.
                for &i in &grid.active_boundary {
                    drho_boundary[i as usize] = 0.0;
                }
                let out = FluidRatesOut {
                    rates: &mut rates,
                    drho_boundary: &mut drho_boundary,
                    surface_sums: with_sums.then_some(&mut surface_sums),
                };
                fluid_rates(&sets, Some(&diffusion), &terms, out).interactions
            };
            group.throughput(Throughput::Elements(pass()));
            group.bench_function(BenchmarkId::new(name, pos.len()), |bench| {
                bench.iter(|| black_box(pass()))
            });
        }
    }
    group.finish();
}

fn step(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    group.sample_size(10);
    for &n in SIZES {
        let (fluid_pos, walls, dx, eos) = scene(n);
        let mut fluid = FluidParticles::new(1000.0);
        fluid.push_lattice(&fluid_pos, dx, |p| {
            setup::hydrostatic_density(&eos, G, 0.4 - p.z)
        });
        let mut boundary = BoundaryParticles::default();
        boundary.push_lattice(&walls, dx, 1000.0);
        let mut sim = Simulation::new(params(dx, eos), fluid, boundary, domain(), None).unwrap();
        group.throughput(Throughput::Elements(fluid_pos.len() as u64));
        group.bench_function(BenchmarkId::from_parameter(fluid_pos.len()), |bench| {
            bench.iter(|| black_box(sim.step(f64::INFINITY).unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, neighbour_grid, force_loop, step);
criterion_main!(benches);
