//! The case's point probes, sampled from the simulation with the solver's own
//! kernel (the interpolation itself lives in `dambreak_diagnostics::probes`).

use dambreak_diagnostics::probes::{FluidState, Probe, ProbeKind, Probes};
use dambreak_io::case::{self, Case};
use dambreak_sph::kernel::{CubicSpline, SmoothingKernel, WendlandC2};
use dambreak_sph::{KernelKind, Simulation, Vec3};

/// The probes of `case`, if it has any. `offset` turns map coordinates (the
/// case's) into the solver's frame; a wall sensor with a `normal` is read one
/// smoothing length `h` into the fluid.
pub fn build(case: &Case, spacing: f64, h: f64, offset: &Vec3) -> Option<Probes> {
    let p = case.probes.as_ref()?;
    let probes = p
        .points
        .iter()
        .map(|q| Probe {
            name: q.name.clone(),
            kind: match q.kind {
                case::ProbeKind::Pressure => ProbeKind::Pressure,
                case::ProbeKind::Level => ProbeKind::Level,
            },
            at: Vec3::new(q.at.0, q.at.1, q.at.2) - offset
                + q.normal
                    .map_or(Vec3::zeros(), |n| Vec3::new(n.0, n.1, n.2).normalize() * h),
        })
        .collect();
    Some(Probes::new(probes, p.interval_s, spacing))
}

/// Records the probes if a sample is due at the simulation's time.
pub fn sample(probes: &mut Probes, sim: &Simulation) {
    let t = sim.time();
    if !probes.due(t) {
        return;
    }
    let fluid = sim.fluid();
    let pressure = sim.fluid_pressure();
    let volume: Vec<f64> = (0..fluid.len())
        .map(|i| fluid.mass_at(i) / fluid.rho_at(i))
        .collect();
    let state = FluidState {
        pos: &fluid.pos,
        pressure: &pressure,
        volume: &volume,
    };
    let h = sim.params().h;
    match sim.params().kernel {
        KernelKind::CubicSpline => {
            let k = CubicSpline::new(h);
            probes.sample(t, &state, |r| k.w(r), k.support());
        }
        KernelKind::WendlandC2 => {
            let k = WendlandC2::new(h);
            probes.sample(t, &state, |r| k.w(r), k.support());
        }
    }
}
