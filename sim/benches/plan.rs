//! Criterion bench: planning plus pre-flight checks for the default (typical) fracture at a
//! 100 Hz sample rate, and the two halves separately; and the quasi-static force budget (IK,
//! muscles, statics per sample) of the same plan, reported as poses per second.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Isometry3;
use robot_model::RobotModel;
use sim::{
    Anatomy, AnatomySpec, BudgetWorkspace, CheckOptions, CheckWorkspace, Plan, PlanInput,
    PlanOptions, check_plan, quasi_static_budget,
};

fn planning(c: &mut Criterion) {
    let model = RobotModel::robossis().unwrap();
    let anatomy = Anatomy::new(&AnatomySpec::default()).unwrap();
    let input = PlanInput {
        marker_from_proximal: anatomy.base_from_proximal,
        marker_from_distal: anatomy.base_from_proximal * anatomy.proximal_from_distal_start,
        base_from_marker: Isometry3::identity(),
        base_from_ring_start: model.base_from_ring_home,
        proximal_from_distal_target: nalgebra::Isometry3::identity(),
    };
    let options = PlanOptions::default();
    let checks = CheckOptions::default();
    let plan = Plan::new(&model, &input, &options).unwrap();
    eprintln!(
        "default plan: {:.1} s, {} samples at 100 Hz",
        plan.duration_s(),
        plan.samples.len()
    );
    let mut workspace = CheckWorkspace::default();
    let mut group = c.benchmark_group("plan_default_fracture_100hz");
    group.sample_size(30);
    group.bench_function("plan", |b| {
        b.iter(|| Plan::new(&model, black_box(&input), &options).unwrap())
    });
    group.bench_function("checks", |b| {
        b.iter(|| check_plan(&model, &anatomy, black_box(&plan), &checks, &mut workspace))
    });
    group.bench_function("plan_and_checks", |b| {
        b.iter(|| {
            let plan = Plan::new(&model, black_box(&input), &options).unwrap();
            check_plan(&model, &anatomy, &plan, &checks, &mut workspace)
        })
    });
    group.finish();

    let mut group = c.benchmark_group("quasi_static_budget");
    group.sample_size(50);
    let mut budget_workspace = BudgetWorkspace::default();
    for rate_hz in [100.0, 10.0] {
        let plan = Plan::new(
            &model,
            &input,
            &PlanOptions {
                sample_rate_hz: rate_hz,
                ..options
            },
        )
        .unwrap();
        group.throughput(Throughput::Elements(plan.samples.len() as u64));
        group.bench_function(format!("default_plan_{rate_hz}hz"), |b| {
            b.iter(|| {
                quasi_static_budget(&model, &anatomy, black_box(&plan), &mut budget_workspace)
                    .unwrap()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, planning);
criterion_main!(benches);
