//! The flood diagnostics of a terrain run, set up from the case's
//! `diagnostics` section (front path, gauges, observations).

use crate::scene::GroundInfo;
use dambreak_diagnostics::gauges::GaugePoint;
use dambreak_diagnostics::{Diagnostics, DiagnosticsConfig, FrontConfig, observations};
use dambreak_io::case::{self, Case, PathChoice};
use dambreak_terrain::flow_path::{self, FlowPathOptions};
use dambreak_terrain::polyline::Polyline;
use std::path::Path;

/// The diagnostics the case asks for, or None when it has no section.
pub fn build(
    case: &Case,
    ground: Option<&GroundInfo>,
    spacing: f64,
    case_file: &Path,
) -> Result<Option<(Diagnostics, bool)>, String> {
    let Some(d) = &case.diagnostics else {
        return Ok(None);
    };
    let Some(ground) = ground else {
        return Err("diagnostics: needs a terrain scene".into());
    };
    let dem = &ground.dem;
    let mut cfg = DiagnosticsConfig::new(spacing);
    cfg.sample_interval_s = d.sample_interval_s;
    cfg.min_particles = d.min_particles;
    if let Some(a) = d.arrival_depth_m {
        cfg.arrival_depth_m = a;
    }
    cfg.gauge_interval_s = d.gauge_interval_s;
    cfg.snapshot_times_s = d.snapshot_times_s.clone();
    cfg.speed_frames = d.speed_frames;
    cfg.sea = ground.sea_cells.clone();
    cfg.gauges = d
        .gauges
        .iter()
        .map(|g| GaugePoint {
            name: g.name.clone(),
            x: g.x,
            y: g.y,
        })
        .collect();
    let mut stop_at_end = false;
    if let Some(f) = &d.front {
        let path = front_path(f, ground)?;
        tracing::info!(
            length_m = path.length(),
            points = path.points().len(),
            "front path"
        );
        cfg.front = Some(FrontConfig {
            path,
            bin_m: f.bin_m.unwrap_or(spacing),
            min_particles: f.min_particles,
            leading_volume_m3: f
                .leading_volume_m3
                .unwrap_or(0.01 * ground.flood_water_m3)
                .max(f64::MIN_POSITIVE),
            interval_s: f.interval_s,
            dam: ground
                .dam_line
                .clone()
                .zip(ground.upstream_point)
                .map(|(line, p)| dambreak_diagnostics::front::DamSide {
                    line,
                    upstream_point: p,
                }),
        });
        stop_at_end = f.stop_at_path_end;
    }
    if let Some(case::Observations::Malpasset(dir)) = &d.observations {
        let dir = dambreak_io::reference::resolve_data_path(dir, case_file)
            .map_err(|e| format!("diagnostics.observations: {e}"))?;
        cfg.observations =
            observations::malpasset(&dir).map_err(|e| format!("diagnostics.observations: {e}"))?;
    }
    let diag = Diagnostics::new(dem, cfg);
    let off = diag.gauges().off_grid();
    if !off.is_empty() {
        tracing::warn!(
            "gauges off the DEM or on NoData, never recorded: {}",
            off.join(", ")
        );
    }
    Ok(Some((diag, stop_at_end)))
}

fn front_path(f: &case::FrontPath, ground: &GroundInfo) -> Result<Polyline, String> {
    match &f.path {
        PathChoice::Polyline(points) => {
            Polyline::new(points.clone()).map_err(|e| format!("diagnostics.front.path: {e}"))
        }
        PathChoice::SteepestDescent => {
            let dam = ground.dam_line.as_ref().ok_or(
                "diagnostics.front.path = steepest_descent: starts at the dam, but the scene has no dam line (reservoir.dam_line or initial_depth.dam_line); give a polyline([...])",
            )?;
            let dem = &ground.dem;
            let start = flow_path::lowest_point_on_line(dem, dam, 0.25 * dem.cell_size().0)
                .ok_or("diagnostics.front.path: the dam line never crosses valid terrain")?;
            let opts = FlowPathOptions {
                stop_below: ground.sea_level,
                max_length_m: f64::INFINITY,
            };
            flow_path::steepest_descent(dem, start, &opts)
                .map_err(|e| format!("diagnostics.front.path = steepest_descent: {e}"))
        }
    }
}
