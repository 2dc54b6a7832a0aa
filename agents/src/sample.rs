//! The state sample an agent publishes.

use glam::DVec3;

/// What agent j publishes at step k: (p_j[k], v_j[k], u_j[k-1]).
///
/// `u` is the acceleration applied on the *previous* step, because that is the newest
/// one anyone can see when the controllers of step k run (u_j[-1] = 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub step: u64,
    pub p: DVec3,
    pub v: DVec3,
    pub u: DVec3,
}
