//! Wall-clock timings of the stages, for the report.

use std::time::Instant;

/// Timings of the stages, s.
#[derive(Default)]
pub struct Timings(pub Vec<(&'static str, f64)>);

impl Timings {
    /// Time one stage.
    pub fn time<T>(&mut self, name: &'static str, f: impl FnOnce() -> T) -> T {
        let start = Instant::now();
        let out = f();
        self.0.push((name, start.elapsed().as_secs_f64()));
        out
    }
}
