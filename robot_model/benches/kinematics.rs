//! Criterion benches of the kinematics: inverse kinematics, forward kinematics (Newton from
//! home), the Jacobian with its conditioning measure, and the statics, at a typical
//! mid-reduction pose (30 mm, 10 degrees from home).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
use robot_model::RobotModel;

fn typical_pose(model: &RobotModel) -> Isometry3<f64> {
    let home = model.base_from_ring_home;
    Isometry3::from_parts(
        Translation3::from(home.translation.vector + Vector3::new(0.012, -0.018, 0.021)),
        UnitQuaternion::from_scaled_axis(Vector3::new(0.08, -0.1, 0.12)) * home.rotation,
    )
}

fn kinematics(c: &mut Criterion) {
    let model = RobotModel::robossis().unwrap();
    let pose = typical_pose(&model);
    let ik = model.inverse_kinematics(&pose).unwrap();
    let actuated = ik.joints.actuated();
    let load = Vector6::new(30.0, -40.0, -450.0, 2.0, -3.0, 5.0);

    c.bench_function("ik", |b| {
        b.iter(|| model.inverse_kinematics(black_box(&pose)).unwrap())
    });
    c.bench_function("fk_from_home", |b| {
        b.iter(|| {
            model
                .forward_kinematics(black_box(&actuated), None)
                .unwrap()
        })
    });
    c.bench_function("jacobian", |b| b.iter(|| model.jacobian(black_box(&ik))));
    c.bench_function("inverse_condition", |b| {
        b.iter(|| model.inverse_condition(black_box(&ik)))
    });
    c.bench_function("statics", |b| {
        b.iter(|| model.statics(black_box(&ik), black_box(&load)).unwrap())
    });
    c.bench_function("ik_plus_statics", |b| {
        b.iter(|| {
            let ik = model.inverse_kinematics(black_box(&pose)).unwrap();
            model.statics(&ik, black_box(&load)).unwrap()
        })
    });
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
