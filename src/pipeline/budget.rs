//! Run budgets: a run's memory and time, estimated from its counts (plan samples, twin steps
//! and solver substeps, image pixels, sweep cases) before it allocates, and refused beyond the
//! stated budget. `--force` goes past the time budget, never past the memory one.

use std::fmt;

use crate::error::{Error, Result};

/// Memory a run may take, bytes (2 GiB: well inside the 2-core CI machine's memory, with room
/// for the second core's run alongside).
pub const MEMORY_BUDGET_BYTES: u64 = 2 << 30;

/// Wall time a run may take before `--force` is needed, s (30 minutes).
pub const TIME_BUDGET_S: f64 = 1800.0;

/// Wall time of one solver substep of the twin on one core, s: 40 us, measured on the shared
/// 2-core machine on 2026-12-16 (the default scenario on the gait2392 femur: 449 000 substeps,
/// settling included, in 17.8 s, each of its two simulations on its own core; 38 us when first
/// measured). The speed bench (`cargo bench -p sim --bench twin_speed`) gives the one-core figure
/// with nothing alongside (29 to 34 us the same day). An estimate, so the time budget is a guard
/// against runs that would not end, not a prediction to the second.
pub const SUBSTEP_COST_S: f64 = 40e-6;

/// Bytes the planner keeps per setpoint sample.
pub const SAMPLE_BYTES: u64 = std::mem::size_of::<sim::Sample>() as u64;

/// What a run will do and take, counted before it starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunEstimate {
    /// Setpoint samples of the plan.
    pub plan_samples: u64,
    /// Twin steps of each simulation (the plan and the hold).
    pub twin_steps: u64,
    /// Solver substeps over every simulation of the run.
    pub solver_substeps: u64,
    /// Pixels rendered (both views).
    pub image_pixels: u64,
    /// Memory held at the peak, bytes.
    pub memory_bytes: u64,
    /// Wall time, s.
    pub seconds: f64,
}

/// The counts of one run of a scenario.
pub struct RunCounts {
    /// The plan's duration, s.
    pub plan_duration_s: f64,
    /// Its sample rate, Hz.
    pub sample_rate_hz: f64,
    /// The hold after it, s.
    pub hold_s: f64,
    /// The twin's step, s.
    pub step_s: f64,
    /// Solver substeps per step.
    pub substeps: usize,
    /// Simulations run, each with its own plan (`run`: the plan from the images and the one
    /// from the true poses, side by side on two cores; a sweep case: one).
    pub simulations: usize,
    /// Muscles in the model.
    pub muscles: usize,
    /// Detector pixels per view.
    pub pixels_per_view: u64,
    /// Whether every step is also kept as a CSV row.
    pub csv: bool,
}

impl RunEstimate {
    /// The estimate of a run from its counts.
    pub fn of(c: &RunCounts) -> Self {
        let plan_samples = (c.plan_duration_s * c.sample_rate_hz).ceil().max(0.0) as u64 + 1;
        let twin_steps = ((c.plan_duration_s + c.hold_s) / c.step_s).ceil().max(0.0) as u64 + 1;
        let simulations = c.simulations as u64;
        let solver_substeps = twin_steps
            .saturating_mul(c.substeps as u64)
            .saturating_mul(simulations);
        let image_pixels = 2 * c.pixels_per_view;
        // Each kept state: its fixed part and the muscles' lengths and tensions; a CSV row is
        // about 24 characters a column over 8 + 12 + muscles columns.
        let state_bytes = std::mem::size_of::<sim::TwinState>() as u64 + 16 * c.muscles as u64;
        let csv_bytes = if c.csv {
            24 * (20 + c.muscles as u64)
        } else {
            0
        };
        // The renderer keeps a few f64 planes per view; the images are 16-bit.
        let image_bytes = image_pixels * (4 * 8 + 2);
        // One plan per simulation (at least the one that was checked).
        let memory_bytes = plan_samples
            .saturating_mul(SAMPLE_BYTES)
            .saturating_mul(simulations.max(1))
            .saturating_add(
                twin_steps
                    .saturating_mul(state_bytes)
                    .saturating_mul(simulations),
            )
            .saturating_add(twin_steps.saturating_mul(csv_bytes))
            .saturating_add(image_bytes);
        RunEstimate {
            plan_samples,
            twin_steps,
            solver_substeps,
            image_pixels,
            memory_bytes,
            // Up to two simulations run side by side, one per core.
            seconds: solver_substeps as f64 * SUBSTEP_COST_S / simulations.clamp(1, 2) as f64,
        }
    }

    /// Refuse a run beyond the memory budget, or beyond the time budget unless `force`.
    pub fn check(&self, what: &str, force: bool) -> Result<()> {
        if self.memory_bytes > MEMORY_BUDGET_BYTES {
            return Err(Error::bad_input(format!(
                "{what} would take about {} of memory ({self}); the budget is {} and --force does not lift it: lower plan.sample_rate_hz, simulation.hold_s or the number of cases, or raise simulation.step_ms",
                gib(self.memory_bytes),
                gib(MEMORY_BUDGET_BYTES)
            )));
        }
        if self.seconds > TIME_BUDGET_S && !force {
            return Err(Error::bad_input(format!(
                "{what} would take about {:.0} min ({self}); the budget is {:.0} min: raise simulation.step_ms, lower simulation.substeps or simulation.hold_s, or pass --force to run it anyway",
                self.seconds / 60.0,
                TIME_BUDGET_S / 60.0
            )));
        }
        Ok(())
    }
}

fn gib(bytes: u64) -> String {
    format!("{:.2} GiB", bytes as f64 / f64::from(1u32 << 30))
}

impl fmt::Display for RunEstimate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} plan samples, {} twin steps, {} solver substeps, {} pixels",
            self.plan_samples, self.twin_steps, self.solver_substeps, self.image_pixels
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts() -> RunCounts {
        RunCounts {
            plan_duration_s: 44.0,
            sample_rate_hz: 100.0,
            hold_s: 1.0,
            step_s: 2e-3,
            substeps: 20,
            simulations: 2,
            muscles: 11,
            pixels_per_view: 1024 * 1024,
            csv: false,
        }
    }

    #[test]
    fn the_default_run_counts_by_hand_and_fits_the_budget() {
        let e = RunEstimate::of(&counts());
        assert_eq!(e.plan_samples, 4401);
        assert_eq!(e.twin_steps, 22_501);
        assert_eq!(e.solver_substeps, 2 * 20 * 22_501);
        assert!(e.check("the default", false).is_ok());
    }

    #[test]
    fn a_tiny_step_is_refused_unless_forced_and_memory_never() {
        let slow = RunEstimate::of(&RunCounts {
            step_s: 1e-4,
            substeps: 200,
            hold_s: 60.0,
            ..counts()
        });
        assert!(slow.memory_bytes < MEMORY_BUDGET_BYTES);
        let refused = slow.check("the run", false);
        assert!(refused.is_err_and(|e| e.message.contains("--force")));
        assert!(slow.check("the run", true).is_ok());
        let huge = RunEstimate::of(&RunCounts {
            sample_rate_hz: 1e7,
            ..counts()
        });
        assert!(
            huge.check("the run", true)
                .is_err_and(|e| e.message.contains("memory"))
        );
    }
}
