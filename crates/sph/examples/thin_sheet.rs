//! `cargo run --release -p dambreak-sph --example thin_sheet`: how a thin
//! sheet of water slides down a gentle slope of boundary particles with no
//! friction at all (free slip: the walls' viscosity off, no bed friction),
//! for each wall model, sheet depth and slope.
//!
//! Down a smooth frictionless slope of angle theta water accelerates at
//! g sin(theta) from rest, however thin. Boundary particles are not smooth:
//! the floor is a lattice of bumps a spacing apart, and a sheet one or two
//! particles deep rides them. This measures what that costs, so that it can
//! be set against the bed friction a flood model means to have
//! (`scheme.bed_friction_manning`).
//!
//! The scheme is the terrain cases' (`delta`: Wendland C2 at h = 1.42 dx,
//! density diffusion 0.1, alpha = 0.01) at dx = 0.05 m. A sheet 1, 2 or 4
//! particles deep covers the whole floor of an 8 x 1 m tank, at rest;
//! gravity is tilted by theta along x (the same as tilting the tank). The
//! sheet's ends then send waves inwards (the upper end drains, the lower
//! piles up against the wall) at about sqrt(g d), which reach the middle
//! (3 <= x <= 5 m, 0.25 <= y <= 0.75 m) only after 2 s: until then the
//! middle is a part of an endless sheet. The table gives its mean speed
//! along x at 1 s and 2 s over the frictionless g sin(theta) t, and the
//! Froude number u / sqrt(g dx) of the frictionless sheet at 2 s.
//!
//! The flow is the same at any scale with the same Froude number, slope,
//! depth in spacings and c_s / u (here c_s = 20 m/s, at least 10 u). At
//! dx = 20 m the shallow half of Malpasset's reservoir, under 20 m deep, is
//! a sheet one particle deep that has to start from rest towards the
//! breach: the first column (README, Malpasset).
//!
//! The rows with the free-surface floor are Malpasset's scheme: the floor
//! takes a one-particle sheet's tension away, which could have been what
//! holds it.

use dambreak_sph::*;

const DX: f64 = 0.05;
const G: f64 = 9.81;

fn params(boundary: BoundaryModel, floor: Option<f64>, slope_deg: f64) -> SchemeParams {
    let theta = slope_deg.to_radians();
    SchemeParams {
        kernel: KernelKind::WendlandC2,
        h: 1.42 * DX,
        eos: Tait::new(1000.0, 20.0, 7),
        sound_speed_rule: SoundSpeedRule::Fixed,
        viscosity: 1e-3,
        artificial_viscosity: 0.01,
        xi: CLEARY_XI_3D,
        wall_viscosity_factor: 0.0,
        eta2_over_h2: 0.01,
        gravity: G * Vec3::new(theta.sin(), 0.0, -theta.cos()),
        density_diffusion: Some(0.1),
        boundary,
        time_step: TimeStepFactors::default(),
        density_band: (0.8, 1.25),
        tensile_correction: None,
        free_surface_floor: floor,
        bed_friction: None,
    }
}

/// The floor (and the walls of a long tank, far from the sheet) with each
/// particle's mirror image across the tank's inside, which mDBC needs.
fn walls(boundary: BoundaryModel) -> BoundaryParticles {
    let (lo, hi) = (Vec3::zeros(), Vec3::new(8.0, 1.0, 0.3));
    let pos = setup::tank_walls(lo, hi, DX, 2);
    let mut walls = BoundaryParticles::default();
    walls.push_lattice(&pos, DX, 1000.0);
    if boundary == BoundaryModel::ModifiedDynamic {
        walls.ghost = pos
            .iter()
            .map(|p| setup::mirror_into_box(p, &lo, &hi))
            .collect();
    }
    walls
}

fn domain() -> Domain {
    Domain {
        min: Vec3::new(-0.5, -0.5, -0.5),
        max: Vec3::new(8.5, 1.5, 1.0),
    }
}

/// The sheet's speed at 1 s and 2 s over the frictionless g sin(theta) t.
fn slide(
    boundary: BoundaryModel,
    floor: Option<f64>,
    layers: f64,
    slope_deg: f64,
) -> Result<[f64; 2], SphError> {
    let lattice = setup::lattice_box(Vec3::zeros(), Vec3::new(8.0, 1.0, layers * DX), DX);
    let mut fluid = FluidParticles::default();
    fluid.push_lattice(&lattice, DX, |_| 1000.0);
    let params = params(boundary, floor, slope_deg);
    let mut sim = Simulation::new(params, fluid, walls(boundary), domain(), None)?;
    let along = G * slope_deg.to_radians().sin();
    let mut ratio = [0.0; 2];
    for (k, t) in [1.0, 2.0].into_iter().enumerate() {
        while sim.time() < t {
            sim.step(t)?;
        }
        let f = sim.fluid();
        let middle: Vec<usize> = (0..f.len())
            .filter(|&i| (f.pos[i].x - 4.0).abs() <= 1.0 && (f.pos[i].y - 0.5).abs() <= 0.25)
            .collect();
        let u = middle.iter().map(|&i| f.vel[i].x).sum::<f64>() / middle.len() as f64;
        ratio[k] = u / (along * t);
    }
    Ok(ratio)
}

fn main() -> Result<(), SphError> {
    println!(
        "| walls | layers | slope | Fr at 2 s, frictionless | speed over g sin(theta) t at 1 s / 2 s |"
    );
    println!("|---|---|---|---|---|");
    let row = |name: &str, boundary, floor, layers: f64, slope: f64| -> Result<(), SphError> {
        let fr = G * slope.to_radians().sin() * 2.0 / (G * DX).sqrt();
        let [one, two] = slide(boundary, floor, layers, slope)?;
        println!("| {name} | {layers} | {slope} deg | {fr:.2} | {one:.2} / {two:.2} |");
        Ok(())
    };
    for layers in [1.0, 2.0, 4.0] {
        for slope in [0.5, 1.0, 2.0, 5.0] {
            row("dynamic", BoundaryModel::Dynamic, None, layers, slope)?;
        }
    }
    // Malpasset's scheme has the free-surface floor (`scheme.free_surface_floor`):
    // no tension at the surface, which a sheet one particle deep is all of.
    for layers in [1.0, 2.0] {
        for slope in [0.5, 1.0, 2.0] {
            row(
                "dynamic, floor 0.97",
                BoundaryModel::Dynamic,
                Some(0.97),
                layers,
                slope,
            )?;
        }
    }
    for (name, boundary) in [
        ("modified_dynamic", BoundaryModel::ModifiedDynamic),
        ("extrapolated", BoundaryModel::Extrapolated),
    ] {
        for layers in [1.0, 2.0] {
            row(name, boundary, None, layers, 1.0)?;
        }
    }
    Ok(())
}
