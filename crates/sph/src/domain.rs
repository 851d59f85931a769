//! The simulated region: particles outside it are removed and counted as
//! outflow; solids are where fluid must never be (a leak diagnostic).

use crate::particles::Vec3;

/// Axis-aligned box; fluid leaving it is removed and its mass counted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Domain {
    pub min: Vec3,
    pub max: Vec3,
}

impl Domain {
    #[inline]
    pub fn contains(&self, p: &Vec3) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] < self.max[i])
    }
}

/// Where fluid is absorbed instead of simulated (the sea, say): a particle
/// inside is removed and its mass counted apart from the outflow.
pub trait Sink: Send + Sync {
    fn absorbs(&self, p: &Vec3) -> bool;
}

/// The volume occupied by walls or ground. A fluid particle inside it has
/// leaked through the boundary: the solver counts such particles.
pub trait Solid: Send + Sync {
    fn contains(&self, p: &Vec3) -> bool;
}

/// The walls and floor of an open-topped rectangular tank: the slab of
/// thickness `thickness` around the interior [inner_min, inner_max], where
/// inner_max.z is the height of the wall tops.
#[derive(Clone, Copy, Debug)]
pub struct TankWalls {
    pub inner_min: Vec3,
    pub inner_max: Vec3,
    pub thickness: f64,
}

impl Solid for TankWalls {
    fn contains(&self, p: &Vec3) -> bool {
        let t = self.thickness;
        let in_outer = p.x >= self.inner_min.x - t
            && p.x <= self.inner_max.x + t
            && p.y >= self.inner_min.y - t
            && p.y <= self.inner_max.y + t
            && p.z >= self.inner_min.z - t
            && p.z <= self.inner_max.z;
        let in_inner = p.x > self.inner_min.x
            && p.x < self.inner_max.x
            && p.y > self.inner_min.y
            && p.y < self.inner_max.y
            && p.z > self.inner_min.z;
        in_outer && !in_inner
    }
}
