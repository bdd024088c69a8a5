//! The arms' weight as a ring load, against first principles: its components are the
//! derivatives of the arms' gravitational potential with respect to the ring pose (finite
//! differences through the inverse kinematics), at home and at displaced poses.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{model, pose_from_home};
use nalgebra::{Isometry3, Vector3};
use robot_model::{RobotModel, apply_twist};

/// sum over arm links of m g . c, J (minus the potential energy).
fn work_function(m: &RobotModel, pose: &Isometry3<f64>, g: &Vector3<f64>) -> f64 {
    let ik = m.inverse_kinematics(pose).unwrap();
    let links = m.arm_link_poses(&ik.joints);
    m.arms
        .iter()
        .zip(&links)
        .flat_map(|(arm, poses)| {
            arm.links
                .inertials
                .iter()
                .zip(poses)
                .map(|(i, p)| i.mass_kg * g.dot(&(p * i.p_com_in_link).coords))
        })
        .sum()
}

#[test]
fn arm_weight_wrench_is_the_gradient_of_the_arms_potential() {
    let m = model();
    let g = Vector3::new(-9.81, 0.0, 0.0);
    for (t, r) in [
        ([0.0; 3], [0.0; 3]),
        ([0.02, -0.03, 0.04], [0.1, -0.2, 0.3]),
        ([-0.04, 0.01, 0.08], [-0.15, 0.05, -0.4]),
    ] {
        let pose = pose_from_home(&m, t, r);
        let ik = m.inverse_kinematics(&pose).unwrap();
        let wrench = m.arm_weight_wrench(&ik, &g).unwrap();
        let h = 1e-6;
        for k in 0..6 {
            let mut e = [0.0; 6];
            e[k] = h;
            let step = |s: f64| {
                apply_twist(
                    &pose,
                    Vector3::new(e[0], e[1], e[2]) * s,
                    Vector3::new(e[3], e[4], e[5]) * s,
                )
            };
            let numeric = (work_function(&m, &step(1.0), &g) - work_function(&m, &step(-1.0), &g))
                / (2.0 * h);
            assert!(
                (wrench[k] - numeric).abs() < 1e-5 * (1.0 + numeric.abs()),
                "pose {t:?} {r:?}, component {k}: {} against {numeric}",
                wrench[k]
            );
        }
    }
}
