//! The robot's controller, separate from the plant (as a Drake system): from what the robot's
//! own sensors report and the reference it is given, the drive commands of one step. It sees
//! only encoder positions, motor efforts and optional force sensors, never the simulation's
//! truth.

use nalgebra::Vector3;
use robot_model::ACTUATOR_COUNT;

use crate::twin::input::Drive;

/// What the robot's sensors report after a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensed {
    /// Simulated time of the reading, s.
    pub time_s: f64,
    /// The drives' own encoders: positions of the actuated joints (swing rad, extend m, per
    /// arm), as the servo closes on them.
    pub positions: [f64; ACTUATOR_COUNT],
    /// The joint-side encoders after the transmissions, same units (`None` without them).
    pub joint_positions: Option<[f64; ACTUATOR_COUNT]>,
    /// Motor efforts (swing N·m, extend N, per arm).
    pub efforts: [f64; ACTUATOR_COUNT],
    /// A force/torque sensor between the moving ring and the distal pins: the force the pins
    /// carry, base frame, N (`None` without a sensor).
    pub pin_force_in_base_n: Option<Vector3<f64>>,
    /// Each drive's amplifier current limit as an effort, N·m or N, as the drive reports it
    /// (`None`: unpowered, braked or jammed).
    pub current_limits: [Option<f64>; ACTUATOR_COUNT],
}

/// What the controller runs with besides its sensors: its integral rate and each drive's gains
/// and rating (the twin's options and the robot's ratings, compiled once per run).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoSettings {
    /// Rate of the integral action on the encoder error, 1/s.
    pub integral_rate_per_s: f64,
    /// Each drive's servo stiffness and damping: (N·m/rad, N·m·s/rad) for a swing, (N/m, N·s/m)
    /// for an extend.
    pub gains: [(f64, f64); ACTUATOR_COUNT],
    /// Each drive's effort rating, N·m or N: the servo's force limit.
    pub max_effort: [f64; ACTUATOR_COUNT],
}

/// Where the controller is told to go this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Setpoints at the step's end (swing rad, extend m, per arm).
    pub setpoints: [f64; ACTUATOR_COUNT],
    /// Their rates, rad/s or m/s.
    pub rates: [f64; ACTUATOR_COUNT],
}

/// The position servos of the six drives: PD (in the drive, at the solver's rate) with integral
/// action at the step rate on the encoder error, so that a load is held without offset.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoController {
    /// The integrators, rad or m (the offset that holds the load).
    pub integral: [f64; ACTUATOR_COUNT],
    /// The last step's setpoints, where this step's targets start.
    previous: [f64; ACTUATOR_COUNT],
}

impl ServoController {
    /// A controller holding `setpoints` with the integrators preloaded to `integral`.
    pub fn new(setpoints: [f64; ACTUATOR_COUNT], integral: [f64; ACTUATOR_COUNT]) -> Self {
        Self {
            integral,
            previous: setpoints,
        }
    }

    /// The last setpoints given.
    pub fn setpoints(&self) -> [f64; ACTUATOR_COUNT] {
        self.previous
    }

    /// The drive commands of one step of `dt_s` towards `reference`, in the encoders'
    /// coordinates (rad, m).
    pub fn command(
        &mut self,
        settings: &ServoSettings,
        sensed: &Sensed,
        reference: &Reference,
        dt_s: f64,
    ) -> [Drive; ACTUATOR_COUNT] {
        let rate = settings.integral_rate_per_s;
        std::array::from_fn(|k| {
            let setpoint = reference.setpoints[k];
            self.integral[k] += rate * (setpoint - sensed.positions[k]) * dt_s;
            let (stiffness, damping) = settings.gains[k];
            let drive = Drive::Servo {
                target_start: self.previous[k] + self.integral[k],
                target_end: setpoint + self.integral[k],
                rate: reference.rates[k],
                stiffness,
                damping,
                max_effort: settings.max_effort[k],
            };
            self.previous[k] = setpoint;
            drive
        })
    }
}
