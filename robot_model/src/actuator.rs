//! Typed addresses of the six actuators: which arm, and which of its two driven joints. The
//! 6-vectors of setpoints, efforts and Jacobian rows are in [`ActuatorId::ALL`] order.

use serde::Serialize;

use crate::model::{ACTUATOR_COUNT, ARM_COUNT, JointSpec, RobotModel};

/// The two driven joints of an arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ActuatorKind {
    /// The revolute swing joint at the fixed ring: a torque, N m; a rate, rad/s.
    Swing,
    /// The prismatic extend joint along the arm: a force, N; a speed, m/s.
    Extend,
}

impl ActuatorKind {
    /// Unit of the effort: `N m` or `N`.
    pub fn effort_unit(self) -> &'static str {
        match self {
            ActuatorKind::Swing => "N m",
            ActuatorKind::Extend => "N",
        }
    }

    /// Unit of the joint speed: `rad/s` or `m/s`.
    pub fn speed_unit(self) -> &'static str {
        match self {
            ActuatorKind::Swing => "rad/s",
            ActuatorKind::Extend => "m/s",
        }
    }
}

/// One actuator: arm `arm` (0, 1, 2 in the URDF's loop-closure order) and its joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct ActuatorId {
    /// The arm, 0 to 2.
    pub arm: usize,
    /// Its swing or extend joint.
    pub kind: ActuatorKind,
}

impl ActuatorId {
    /// Every actuator, in the order of the 6-vectors: arm 1 swing, arm 1 extend, arm 2 swing, ...
    pub const ALL: [ActuatorId; ACTUATOR_COUNT] = {
        let mut all = [ActuatorId {
            arm: 0,
            kind: ActuatorKind::Swing,
        }; ACTUATOR_COUNT];
        let mut arm = 0;
        while arm < ARM_COUNT {
            all[2 * arm] = ActuatorId {
                arm,
                kind: ActuatorKind::Swing,
            };
            all[2 * arm + 1] = ActuatorId {
                arm,
                kind: ActuatorKind::Extend,
            };
            arm += 1;
        }
        all
    };

    /// Its position in the 6-vectors.
    pub fn index(self) -> usize {
        2 * self.arm
            + match self.kind {
                ActuatorKind::Swing => 0,
                ActuatorKind::Extend => 1,
            }
    }

    /// The actuator at position `index` of the 6-vectors (`None` past the sixth).
    pub fn at(index: usize) -> Option<ActuatorId> {
        Self::ALL.get(index).copied()
    }
}

impl RobotModel {
    /// The joint an actuator drives.
    pub fn actuator(&self, id: ActuatorId) -> &JointSpec {
        let arm = &self.arms[id.arm];
        match id.kind {
            ActuatorKind::Swing => &arm.swing,
            ActuatorKind::Extend => &arm.extend,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_and_indices_are_one_to_one() {
        for (k, id) in ActuatorId::ALL.iter().enumerate() {
            assert_eq!(id.index(), k);
            assert_eq!(ActuatorId::at(k), Some(*id));
        }
        assert_eq!(ActuatorId::at(6), None);
    }

    #[test]
    fn each_id_names_the_joint_of_its_kind() {
        let model = RobotModel::robossis().unwrap_or_else(|e| panic!("{e}"));
        for (id, joint) in ActuatorId::ALL.iter().zip(model.actuators()) {
            assert_eq!(model.actuator(*id).name, joint.name);
            let kind = match id.kind {
                ActuatorKind::Swing => crate::JointKind::Revolute,
                ActuatorKind::Extend => crate::JointKind::Prismatic,
            };
            assert_eq!(joint.kind, kind, "{}", joint.name);
        }
    }
}
