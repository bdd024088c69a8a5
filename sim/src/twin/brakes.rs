//! The holding brakes: spring-applied, on each drive's motor side, so that what they hold goes
//! through the drive's transmission. A brake's friction builds from nothing when its power is
//! cut to its holding effort over its engagement time, and above its holding effort it slips.

use serde::Serialize;

/// The brakes of every drive (from `[safety]`, else its defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Brakes {
    /// The holding effort, times the drive's rating: at 1 or below, what a brake holds never
    /// loads its drive's transmission past the rating, and a load above it makes the brake
    /// slip instead.
    pub holding_ratio: f64,
    /// Time from the power cut to the full holding effort, s: the armature's travel and the
    /// friction's build-up, taken as a linear rise.
    pub engage_s: f64,
}

impl Brakes {
    /// The holding effort of a brake on a drive rated `rating` (N·m or N), `since_s` after its
    /// power was cut, N·m or N.
    pub fn holding(&self, rating: f64, since_s: f64) -> f64 {
        let rise = if self.engage_s > 0.0 {
            (since_s / self.engage_s).clamp(0.0, 1.0)
        } else {
            1.0
        };
        self.holding_ratio * rating * rise
    }
}
