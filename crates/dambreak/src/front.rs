//! Surge-front tracking along +x, sampled during the run (not from frames, so
//! no frame interval hides the front's progress).

use dambreak_sph::Vec3;

/// Samples of the front position (serialised whole for checkpoints).
#[derive(serde::Serialize, serde::Deserialize)]
pub struct FrontTracker {
    origin: f64,
    bin: f64,
    min_particles: usize,
    interval: f64,
    next: f64,
    pub samples: Vec<(f64, f64)>,
}

impl FrontTracker {
    pub fn new(origin: f64, bin: f64, min_particles: usize, interval: f64) -> Self {
        Self {
            origin,
            bin,
            min_particles,
            interval,
            next: 0.0,
            samples: Vec::new(),
        }
    }

    /// Records the front if a sample is due at `time`.
    pub fn sample(&mut self, time: f64, pos: &[Vec3]) {
        if time + 1e-12 < self.next {
            return;
        }
        self.next += self.interval * ((time - self.next) / self.interval + 1.0).floor().max(1.0);
        if let Some(x) = front_position(pos, self.origin, self.bin, self.min_particles) {
            self.samples.push((time, x - self.origin));
        }
    }

    pub fn csv(&self) -> String {
        let mut s = String::from("time_s,front_m\n");
        for (t, x) in &self.samples {
            s.push_str(&format!("{t},{x}\n"));
        }
        s
    }
}

/// The largest x among the particles of the furthest bin (width `bin`, counted
/// from `origin`) that holds at least `min_particles` particles.
pub fn front_position(pos: &[Vec3], origin: f64, bin: f64, min_particles: usize) -> Option<f64> {
    let index = |x: f64| ((x - origin) / bin).floor().max(0.0) as usize;
    let bins = pos.iter().map(|p| index(p.x)).max()? + 1;
    let mut count = vec![0usize; bins];
    let mut furthest = vec![f64::NEG_INFINITY; bins];
    for p in pos {
        let i = index(p.x);
        count[i] += 1;
        furthest[i] = furthest[i].max(p.x);
    }
    (0..bins)
        .rev()
        .find(|&i| count[i] >= min_particles)
        .map(|i| furthest[i])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lone_splash_is_not_the_front() {
        let mut pos: Vec<Vec3> = (0..10)
            .map(|i| Vec3::new(0.1 * i as f64, 0.0, 0.0))
            .collect();
        pos.extend([Vec3::new(0.93, 0.1, 0.0), Vec3::new(0.95, 0.2, 0.0)]);
        pos.push(Vec3::new(3.0, 0.0, 0.0)); // one splashed particle far ahead
        assert_eq!(front_position(&pos, 0.0, 0.1, 3), Some(0.95));
    }
}
