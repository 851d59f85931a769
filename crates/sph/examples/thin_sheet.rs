//! `cargo run --release -p dambreak-sph --example thin_sheet`: how a thin
//! sheet of water slides down a gentle slope of boundary particles with no
//! friction at all (free slip: the walls' viscosity off, no bed friction),
//! for each wall model, sheet depth and slope.
//!
//! Down a smooth frictionless slope of angle theta water accelerates at
//! g sin(theta) from rest, however thin. Boundary particles are not smooth:
//! the floor is a lattice of bumps a spacing apart, which a sheet one or
//! two particles deep could ride. This measures what the walls cost an
//! endless sheet (nothing that matters: 0.96-1.00 of frictionless) and what
//! its draining end costs it, so that both can be set against the bed
//! friction a flood model means to have (`scheme.bed_friction_manning`).
//!
//! The scheme is the terrain cases' (`delta`: Wendland C2 at h = 1.42 dx,
//! density diffusion 0.1, alpha = 0.01) at dx = 0.05 m. A sheet 1, 2 or 4
//! particles deep covers the whole floor of a 20 x 1 m tank, at rest;
//! gravity is tilted by theta along x (the same as tilting the tank). The
//! sheet's ends then send signals inwards (the upper end drains, the lower
//! piles up against the wall). One particle deep these run at about
//! 3.7 m/s, five times sqrt(g dx): at 0.5 deg in a 16 m tank the speed 2 m
//! from either end falls below 0.9 of frictionless at 0.5 s, 4 m from it at
//! 1.1 s, 8 m from it at 2.1 s. So the middle (9 <= x <= 11 m,
//! 0.25 <= y <= 0.75 m) is a part of an endless sheet until about 2.4 s.
//! (The first version of this example had an 8 m tank, whose middle the
//! ends reached at 1.1 s: what it put down to the walls was the ends.)
//! The table gives the middle's mean speed along x at 1 s and 2 s over the
//! frictionless g sin(theta) t, the same for the 2 m next to the upper,
//! draining end (1 <= x <= 3 m), and the Froude number u / sqrt(g dx) of
//! the frictionless sheet at 2 s.
//!
//! The flow is the same at any scale with the same Froude number, slope,
//! depth in spacings and c_s / u (here c_s = 20 m/s, at least 10 u). At
//! dx = 20 m the shallow half of Malpasset's reservoir, under 20 m deep, is
//! a sheet one particle deep that has to start from rest towards the
//! breach, a draining end (README, Malpasset).
//!
//! The rows with the free-surface floor are Malpasset's scheme: the floor
//! takes a one-particle sheet's tension away, which could be what holds
//! its draining end back (it frees it a little: README, Malpasset).
//!
//! A second table (`-- lone`; `-- sheet` runs the first alone) does the
//! same for particles that are not a sheet: one layer at 1.5, 2 or 3
//! spacings apart (at 3 they do not reach each other), each alone on the
//! floor as a draining reservoir leaves them, their mean speed over
//! g sin(theta) t in the middle 6 m. On dynamic walls they do not move:
//! a wall's continuity keeps rho_w minus the fluid's kernel sum over it
//! fixed from the start, and the start leaves a hole under each particle
//! (README, Malpasset).

use dambreak_sph::*;

const DX: f64 = 0.05;
/// The tank's length along the slope [m].
const LENGTH: f64 = 20.0;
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
    let (lo, hi) = (Vec3::zeros(), Vec3::new(LENGTH, 1.0, 0.3));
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
        max: Vec3::new(LENGTH + 0.5, 1.5, 1.0),
    }
}

/// The sheet's speed over the frictionless g sin(theta) t at 1 s and 2 s,
/// in the middle and next to the upper end.
fn slide(
    boundary: BoundaryModel,
    floor: Option<f64>,
    layers: f64,
    slope_deg: f64,
) -> Result<[[f64; 2]; 2], SphError> {
    let lattice = setup::lattice_box(Vec3::zeros(), Vec3::new(LENGTH, 1.0, layers * DX), DX);
    let mut fluid = FluidParticles::new(1000.0);
    fluid.push_lattice(&lattice, DX, |_| 1000.0);
    // The middle, and the 2 m next to the upper end, 0.25 m off the side walls.
    let near = |at: f64| move |p: &Vec3| (p.x - at).abs() <= 1.0 && (p.y - 0.5).abs() <= 0.25;
    let [middle, end] = speed_ratios(
        fluid,
        boundary,
        floor,
        slope_deg,
        [&near(0.5 * LENGTH), &near(2.0)],
    )?;
    Ok([middle, end])
}

/// Runs `fluid` down the slope to 1 s and 2 s; for each region, the mean u
/// of the particles in it over the frictionless g sin(theta) t.
fn speed_ratios<const N: usize>(
    fluid: FluidParticles,
    boundary: BoundaryModel,
    floor: Option<f64>,
    slope_deg: f64,
    regions: [&dyn Fn(&Vec3) -> bool; N],
) -> Result<[[f64; 2]; N], SphError> {
    let params = params(boundary, floor, slope_deg);
    let mut sim = Simulation::new(params, fluid, walls(boundary), domain(), None)?;
    let along = G * slope_deg.to_radians().sin();
    let mut ratio = [[0.0; 2]; N];
    for (k, t) in [1.0, 2.0].into_iter().enumerate() {
        while sim.time() < t {
            sim.step(t)?;
        }
        let f = sim.fluid();
        for (r, inside) in ratio.iter_mut().zip(regions) {
            let near: Vec<usize> = (0..f.len()).filter(|&i| inside(&f.pos[i])).collect();
            let u = near.iter().map(|&i| f.vel_at(i).x).sum::<f64>() / near.len() as f64;
            r[k] = u / (along * t);
        }
    }
    Ok(ratio)
}

/// Particles one layer deep, `gap` spacings apart in x and y: their mean
/// speed over g sin(theta) t at 1 s and 2 s, within 3 m of the middle.
fn lone(
    boundary: BoundaryModel,
    floor: Option<f64>,
    gap: f64,
    slope_deg: f64,
) -> Result<[f64; 2], SphError> {
    let s = gap * DX;
    let (nx, ny) = ((LENGTH / s) as usize, (1.0 / s) as usize);
    let lattice: Vec<Vec3> = (0..nx)
        .flat_map(|i| {
            (0..ny).map(move |j| Vec3::new((i as f64 + 0.5) * s, (j as f64 + 0.5) * s, 0.5 * DX))
        })
        .collect();
    let mut fluid = FluidParticles::new(1000.0);
    fluid.push_lattice(&lattice, DX, |_| 1000.0);
    let middle = |p: &Vec3| (p.x - 0.5 * LENGTH).abs() <= 3.0;
    let [ratio] = speed_ratios(fluid, boundary, floor, slope_deg, [&middle])?;
    Ok(ratio)
}

fn main() -> Result<(), SphError> {
    let part = std::env::args().nth(1);
    if part.as_deref() != Some("lone") {
        sheets()?;
    }
    if part.as_deref() != Some("sheet") {
        lone_particles()?;
    }
    Ok(())
}

fn lone_particles() -> Result<(), SphError> {
    println!();
    println!("| apart | slope | dynamic | dynamic, floor 0.97 | extrapolated |");
    println!("|---|---|---|---|---|");
    for gap in [1.5, 2.0, 3.0] {
        for slope in [0.5, 2.0, 5.0] {
            let mut cells = Vec::new();
            for (boundary, floor) in [
                (BoundaryModel::Dynamic, None),
                (BoundaryModel::Dynamic, Some(0.97)),
                (BoundaryModel::Extrapolated, None),
            ] {
                let [one, two] = lone(boundary, floor, gap, slope)?;
                cells.push(format!("{one:.2} / {two:.2}"));
            }
            println!("| {gap} dx | {slope} deg | {} |", cells.join(" | "));
        }
    }
    Ok(())
}

fn sheets() -> Result<(), SphError> {
    println!(
        "| walls | layers | slope | Fr at 2 s, frictionless | speed over g sin(theta) t at 1 s / 2 s: middle | next to the upper end |"
    );
    println!("|---|---|---|---|---|---|");
    let row = |name: &str, boundary, floor, layers: f64, slope: f64| -> Result<(), SphError> {
        let fr = G * slope.to_radians().sin() * 2.0 / (G * DX).sqrt();
        let [[one, two], [end_one, end_two]] = slide(boundary, floor, layers, slope)?;
        println!(
            "| {name} | {layers} | {slope} deg | {fr:.2} | {one:.2} / {two:.2} | {end_one:.2} / {end_two:.2} |"
        );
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
