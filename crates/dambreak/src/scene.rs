//! Turns a case's scene into particle sets and solver parameters.

use crate::terrain_scene::{self, TerrainReport};
use dambreak_io::case::{Case, Scene, SoundSpeed, Tank, Triple};
use dambreak_sph::{
    BoundaryParticles, Domain, FluidParticles, SchemeParams, Simulation, Sink, Solid,
    SoundSpeedRule, Tait, TankWalls, TensileCorrection, Vec3, setup,
};
use std::path::Path;
use std::sync::Arc;

/// Everything the solver needs to start, plus what the outputs report.
pub struct Built {
    pub params: SchemeParams,
    pub fluid: FluidParticles,
    pub boundary: BoundaryParticles,
    pub domain: Domain,
    pub solid: Arc<dyn Solid>,
    pub spacing: f64,
    /// Drop height used for the speed of sound (when estimated) \[m\].
    pub drop_height: f64,
    /// Where the front probe's distance starts (the back wall, the dam) [m, solver frame].
    pub front_origin_x: f64,
    /// Fluid entering it is removed and counted (the sea as a sink).
    pub sink: Option<Arc<dyn Sink>>,
    /// Map coordinates = solver coordinates + offset (outputs add it back).
    pub offset: Vec3,
    /// What a terrain scene built (DEM, volumes, timings).
    pub terrain: Option<TerrainReport>,
    /// The terrain itself, for the flood diagnostics.
    pub ground: Option<GroundInfo>,
}

/// The DEM a terrain scene ran on (map coordinates), its dam and sea level.
pub struct GroundInfo {
    pub dem: dambreak_terrain::Dem,
    pub dam_line: Option<dambreak_terrain::polyline::Polyline>,
    /// A point on the reservoir's side of the dam line (its seed).
    pub upstream_point: Option<(f64, f64)>,
    pub sea_level: Option<f64>,
    /// The sea's cells on `dem` (row-major), whether the sea is particles
    /// or a sink.
    pub sea_cells: Option<Vec<bool>>,
    /// The water of the reservoir and the initial-depth fill, as the
    /// particles stand for it (the sea's is not counted) [m^3].
    pub flood_water_m3: f64,
}

impl Built {
    /// The solver set up on this scene, with its sink.
    pub fn into_simulation(self) -> Result<Simulation, dambreak_sph::SphError> {
        let mut sim = Simulation::new(
            self.params,
            self.fluid,
            self.boundary,
            self.domain,
            Some(self.solid),
        )?;
        if let Some(sink) = self.sink {
            sim.set_sink(sink);
        }
        Ok(sim)
    }
}

fn v(t: Triple) -> Vec3 {
    Vec3::new(t.0, t.1, t.2)
}

/// `case_file` locates the data bundle for scenes that read files.
pub fn build(case: &Case, case_file: &Path) -> Result<Built, String> {
    match &case.scene {
        Scene::Tank(tank) => build_tank(case, tank),
        Scene::Terrain(t) => terrain_scene::build(case, t, case_file),
    }
}

/// c_s from the case, eq. (6), c_s = 10 V, and whether it follows the flow:
/// V = sqrt(2 g H) with H the scene's `drop_height` unless given, or for
/// `from_flow` V = sqrt(2 g D) with D the depth of the `deepest_water` at the
/// start, raised with the flow's largest speed during the run.
pub fn sound_speed(
    case: &Case,
    drop_height: f64,
    deepest_water: f64,
) -> Result<(f64, SoundSpeedRule), String> {
    let g = v(case.gravity_m_s2).norm();
    let free_fall = |height: f64| {
        if g > 0.0 {
            Ok(Tait::sound_speed_for_velocity(
                Tait::velocity_for_drop_height(g, height),
            ))
        } else {
            let name = match case.fluid.sound_speed {
                SoundSpeed::FromFlow => "from_flow",
                SoundSpeed::FromBulkFlow(_) => "from_bulk_flow(fraction)",
                SoundSpeed::DropHeight(_) => "drop_height(H)",
                _ => "auto",
            };
            Err(format!(
                "fluid.sound_speed = {name} needs gravity to estimate V; give `value(c)` or `velocity(V)`"
            ))
        }
    };
    let fixed = |c: f64| (c, SoundSpeedRule::Fixed);
    match case.fluid.sound_speed {
        SoundSpeed::Auto => free_fall(drop_height).map(fixed),
        SoundSpeed::DropHeight(height) => free_fall(height).map(fixed),
        SoundSpeed::Velocity(vel) => Ok(fixed(Tait::sound_speed_for_velocity(vel))),
        SoundSpeed::Value(c) => Ok(fixed(c)),
        SoundSpeed::FromFlow => {
            free_fall(deepest_water).map(|c| (c, SoundSpeedRule::SEED_FOLLOW_FLOW))
        }
        SoundSpeed::FromBulkFlow(fastest_ignored) => {
            let rule = SoundSpeedRule::bulk_flow(fastest_ignored);
            free_fall(deepest_water).map(|c| (c, rule))
        }
    }
}

/// The solver parameters of a case at particle spacing `dx`.
pub fn scheme_params(
    case: &Case,
    dx: f64,
    (sound_speed, sound_speed_rule): (f64, SoundSpeedRule),
) -> SchemeParams {
    let eos = Tait::new(case.fluid.density_kg_m3, sound_speed, case.fluid.gamma);
    SchemeParams {
        kernel: case.kernel(),
        h: case.h_over_dx() * dx,
        eos,
        sound_speed_rule,
        viscosity: case.fluid.viscosity_pa_s,
        artificial_viscosity: case.artificial_viscosity(),
        xi: case.scheme.xi,
        wall_viscosity_factor: case.scheme.wall_viscosity_factor,
        eta2_over_h2: case.scheme.eta2_over_h2,
        gravity: v(case.gravity_m_s2),
        density_diffusion: case.density_diffusion(),
        boundary: case.scheme.boundary,
        time_step: case.time_step,
        density_band: case.scheme.density_band,
        tensile_correction: (case.scheme.tensile_correction > 0.0).then_some(TensileCorrection {
            epsilon: case.scheme.tensile_correction,
            spacing: dx,
        }),
        free_surface_floor: (case.scheme.free_surface_floor > 0.0)
            .then_some(case.scheme.free_surface_floor),
        bed_friction: (case.scheme.bed_friction_manning > 0.0)
            .then_some(case.scheme.bed_friction_manning),
    }
}

/// What a user should know about a case's scheme before running it: with
/// density diffusion on, a kernel and h/dx that do not hold the start lattice
/// under pressure let water at rest drift (`dambreak_sph::lattice_stability`).
pub fn scheme_warnings(case: &Case) -> Vec<String> {
    let (kernel, h_over_dx) = (case.kernel(), case.h_over_dx());
    let lattice = dambreak_sph::lattice_stability::simple_cubic_lattice(kernel, h_over_dx);
    if case.density_diffusion().is_none() || lattice.is_stable() {
        return Vec::new();
    }
    let k = lattice.wave_vector;
    vec![format!(
        "scheme: the {kernel:?} kernel at h/dx = {h_over_dx} does not hold the start lattice under pressure \
         (a displacement wave at k = ({:.2}, {:.2}, {:.2}) pi/dx grows, at {:.2} % of the lattice's stiffness); \
         with density diffusion on, water at rest will not stay at rest over a long run. \
         WendlandC2 at h/dx 1.40-1.46 holds it (the delta preset uses 1.42)",
        k.x,
        k.y,
        k.z,
        100.0 * lattice.growth
    )]
}

/// The lattice fitted to [lo, hi] (validated: within setup::MAX_STRETCH of dx).
fn fitted(lo: Vec3, hi: Vec3, dx: f64, what: &str) -> Result<setup::FittedLattice, String> {
    setup::FittedLattice::new(lo, hi, dx)
        .ok_or_else(|| format!("{what} {lo:?}..{hi:?} does not fit the {dx} m spacing"))
}

/// Boundary layers of a tank: the case's, or enough for the kernel's support.
fn tank_layers(case: &Case, tank: &Tank) -> usize {
    let dx = tank.spacing_m;
    tank.boundary_layers
        .unwrap_or_else(|| setup::layers_for_support(2.0 * case.h_over_dx() * dx, dx))
}

/// (fluid, boundary) particles a scene will have, counted without building it
/// (tank scenes; a terrain scene's counts need its DEM, so `None`).
pub fn counts_before_build(case: &Case) -> Result<Option<(usize, usize)>, String> {
    let Scene::Tank(tank) = &case.scene else {
        return Ok(None);
    };
    let dx = tank.spacing_m;
    let layers = tank_layers(case, tank);
    let mut fluid = 0;
    for b in &tank.water {
        fluid += fitted(v(b.min), v(b.max), dx, "water block")?.count();
    }
    let interior = fitted(
        v(tank.interior_min),
        v(tank.interior_max),
        dx,
        "tank interior",
    )?;
    let mut boundary = interior.tank_walls_count(layers);
    for ob in &tank.obstacles {
        boundary += fitted(v(ob.min), v(ob.max), dx, "obstacle")?.shell_count(layers);
    }
    Ok(Some((fluid, boundary)))
}

fn build_tank(case: &Case, tank: &Tank) -> Result<Built, String> {
    let dx = tank.spacing_m;
    let gravity = v(case.gravity_m_s2);
    let g = gravity.norm();
    let (inner_min, inner_max) = (v(tank.interior_min), v(tank.interior_max));
    let water_top = tank
        .water
        .iter()
        .map(|b| b.max.2)
        .fold(f64::NEG_INFINITY, f64::max);
    let drop_height = water_top - inner_min.z;
    let deepest_water = tank
        .water
        .iter()
        .map(|b| b.max.2 - b.min.2)
        .fold(0.0, f64::max);
    let params = scheme_params(case, dx, sound_speed(case, drop_height, deepest_water)?);
    let eos = params.eos;

    // Each block and the tank interior get the lattice that fits them exactly.
    let fitted = |lo: Vec3, hi: Vec3, what: &str| fitted(lo, hi, dx, what);
    let mut fluid = FluidParticles::new(eos.rho0);
    for block in &tank.water {
        let (lo, hi) = (v(block.min), v(block.max));
        let surface = hi.z;
        let lattice = fitted(lo, hi, "water block")?;
        fluid.push_with_volume(&lattice.points(), lattice.cell_volume(), |p| {
            setup::hydrostatic_density(&eos, g, surface - p.z)
        });
    }
    if let Some(j) = tank.jitter.filter(|j| *j > 0.0) {
        jitter(&mut fluid.pos, j * dx);
    }
    let layers = tank_layers(case, tank);
    let mut boundary = BoundaryParticles::default();
    let interior = fitted(inner_min, inner_max, "tank interior")?;
    // Each wall particle knows its mirror image in the fluid (mDBC's ghost
    // node): across the tank's inner surface, or out of an obstacle's faces
    // that do not stand on the tank's floor or against its walls.
    let walls = interior.tank_walls(layers);
    boundary.push_mirrored(
        walls
            .iter()
            .map(|p| (*p, setup::mirror_into_box(p, &inner_min, &inner_max))),
        interior.cell_volume(),
        eos.rho0,
    );
    let mut obstacles = Vec::new();
    for ob in &tank.obstacles {
        let (lo, hi) = (v(ob.min), v(ob.max));
        let lattice = fitted(lo, hi, "obstacle")?;
        let touch = 1e-9 * (inner_max - inner_min).norm();
        let exposed =
            [0, 1, 2].map(|a| [lo[a] > inner_min[a] + touch, hi[a] < inner_max[a] - touch]);
        let shell = lattice.shell(layers);
        boundary.push_mirrored(
            shell
                .iter()
                .map(|p| (*p, setup::mirror_out_of_box(p, &lo, &hi, exposed))),
            lattice.cell_volume(),
            eos.rho0,
        );
        obstacles.push((lo, hi));
    }

    let margin = (layers + 2) as f64 * dx;
    let headroom = tank.headroom_m.unwrap_or(inner_max.z - inner_min.z);
    let domain = Domain {
        min: inner_min - Vec3::new(margin, margin, margin),
        max: Vec3::new(
            inner_max.x + margin,
            inner_max.y + margin,
            inner_max.z + headroom.max(margin),
        ),
    };
    let walls = TankWalls {
        inner_min,
        inner_max,
        thickness: layers as f64 * interior.spacing.min(),
    };
    let solid: Arc<dyn Solid> = if obstacles.is_empty() {
        Arc::new(walls)
    } else {
        Arc::new(WallsAndObstacles { walls, obstacles })
    };
    Ok(Built {
        params,
        fluid,
        boundary,
        domain,
        solid,
        spacing: dx,
        drop_height,
        front_origin_x: inner_min.x,
        sink: None,
        offset: Vec3::zeros(),
        terrain: None,
        ground: None,
    })
}

/// A tank's walls and the solid boxes standing in it: fluid inside either has
/// leaked through the boundary.
struct WallsAndObstacles {
    walls: TankWalls,
    obstacles: Vec<(Vec3, Vec3)>,
}

impl Solid for WallsAndObstacles {
    fn contains(&self, p: &Vec3) -> bool {
        self.walls.contains(p)
            || self
                .obstacles
                .iter()
                .any(|(lo, hi)| (0..3).all(|a| p[a] > lo[a] && p[a] < hi[a]))
    }
}

/// Moves each point by a pseudo-random offset in [-amplitude, amplitude] per
/// axis: the same offsets on every run (a fixed-seed generator over the
/// particle index), so perturbed runs stay reproducible.
fn jitter(pos: &mut [Vec3], amplitude: f64) {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        // SplitMix64.
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for p in pos {
        *p += Vec3::new(next(), next(), next()) * amplitude;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tank_counts_before_the_build_are_the_built_ones() {
        let text = r#"Case(
            name: "t",
            scene: tank((
                spacing_m: 0.021,
                interior_min: (0.0, 0.0, 0.0),
                interior_max: (0.61, 0.13, 0.3),
                water: [(min: (0.0, 0.0, 0.0), max: (0.2, 0.13, 0.25)),
                        (min: (0.4, 0.0, 0.0), max: (0.61, 0.13, 0.08))],
                obstacles: [(min: (0.3, 0.02, 0.0), max: (0.4, 0.11, 0.1))],
            )),
            run: (end_time_s: 0.1),
        )"#;
        let case = Case::from_ron(text, Path::new("t.ron")).unwrap();
        let built = build(&case, Path::new("t.ron")).unwrap();
        assert_eq!(
            counts_before_build(&case).unwrap(),
            Some((built.fluid.len(), built.boundary.len()))
        );
    }
}
