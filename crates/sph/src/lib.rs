//! # dambreak-sph: the solver core
//!
//! Weakly-compressible SPH as in Prakash, Debroux & Cleary (the seed paper,
//! eqs. 1-6): a C2 spline kernel, the continuity form of density (eq. 3),
//! momentum with Cleary's viscosity (eq. 4) and the Tait equation of state
//! with c_s = 10 V (eqs. 5-6), over fixed boundary particles (dynamic, with
//! the pressure extrapolated from the fluid, or mDBC: [`BoundaryModel`]).
//!
//! It knows nothing of DEMs or files: give it fluid and boundary particles,
//! a [`SchemeParams`] and a [`Domain`], then call [`Simulation::step`].
//!
//! ```
//! use dambreak_sph::*;
//! let dx = 0.1;
//! let eos = Tait::new(1000.0, 20.0, 7);
//! let params = SchemeParams {
//!     kernel: KernelKind::CubicSpline, h: 1.3 * dx, eos, sound_speed_rule: SoundSpeedRule::Fixed,
//!     viscosity: 1e-3, artificial_viscosity: 0.0,
//!     xi: CLEARY_XI_3D, wall_viscosity_factor: 1.0, eta2_over_h2: 0.01, gravity: Vec3::new(0.0, 0.0, -9.81),
//!     density_diffusion: Some(0.1), boundary: BoundaryModel::Dynamic, time_step: TimeStepFactors::default(), density_band: (0.8, 1.25),
//!     tensile_correction: None, free_surface_floor: None, bed_friction: None,
//! };
//! let (lo, hi) = (Vec3::zeros(), Vec3::new(0.5, 0.3, 0.5));
//! let mut fluid = FluidParticles::new(1000.0);
//! fluid.push_lattice(&setup::lattice_box(lo, Vec3::new(0.2, 0.3, 0.3), dx), dx, |p| {
//!     setup::hydrostatic_density(&eos, 9.81, 0.3 - p.z)
//! });
//! let mut walls = BoundaryParticles::default();
//! walls.push_lattice(&setup::tank_walls(lo, hi, dx, 3), dx, 1000.0);
//! let domain = Domain { min: Vec3::new(-1.0, -1.0, -1.0), max: Vec3::new(1.5, 1.5, 2.0) };
//! let mut sim = Simulation::new(params, fluid, walls, domain, None).unwrap();
//! while sim.time() < 0.05 {
//!     sim.step(0.05).unwrap();
//! }
//! assert!((sim.mass_now() + sim.mass_outflow() - sim.mass_initial()).abs() < 1e-9);
//! ```

mod awake_pool;
mod band_schedule;
pub mod bed_friction;
pub mod boundary_model;
pub mod continuity;
pub mod density_diffusion;
pub mod domain;
pub mod equation_of_state;
mod error;
pub mod fluid_rates;
pub mod free_surface;
pub mod interaction;
pub mod kernel;
pub mod lattice_stability;
pub mod momentum;
pub mod neighbour_batch;
pub mod neighbour_grid;
pub mod params;
pub mod particles;
pub mod predicted_state;
pub mod reduce;
mod scatter;
pub mod setup;
pub mod simd;
pub mod simulation;
pub mod time_step;

pub use boundary_model::BoundaryModel;
pub use domain::{Domain, Sink, Solid, TankWalls};
pub use equation_of_state::{SoundSpeedRule, Tait};
pub use error::SphError;
pub use kernel::KernelKind;
pub use momentum::CLEARY_XI_3D;
pub use params::{SchemeParams, TensileCorrection, TimeStepFactors};
pub use particles::{BoundaryParticles, FluidParticles, Vec3};
pub use predicted_state::Vec3f;
pub use simulation::{EnergyBudget, Simulation, SimulationState, StageTimes, StepReport};
pub use time_step::Limiter;
