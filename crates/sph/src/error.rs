use crate::particles::Vec3;

/// Errors of the solver core.
#[derive(Debug, thiserror::Error)]
pub enum SphError {
    /// The particles or parameters given to the solver make no sense.
    #[error("invalid simulation set-up: {0}")]
    InvalidSetup(String),
    /// The run went unstable; the solver has been put back to the last good step.
    #[error(
        "unstable at step {step} (t = {time:.6} s): fluid particle {particle} at ({x:.4}, {y:.4}, {z:.4}) has {reason}",
        x = position.x, y = position.y, z = position.z
    )]
    Unstable {
        step: u64,
        time: f64,
        particle: u32,
        position: Vec3,
        reason: String,
    },
}
