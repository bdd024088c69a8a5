//! Criterion bench: the registration of both fragments in both views of the default scenario
//! (issue 28's target: under 2 s on 2 cores; xreg needs about 7 s), from the edge method's
//! frames as the pipeline starts it; and, for scale, the CT's resampling of both fragments and
//! the DRR of one fragment at the finest level. Report the medians; compare them as ratios
//! within one run (the machine is shared).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use robossis::pipeline;
use robossis::pipeline::register;
use sim::scenario::ViewPoses;

fn registration(c: &mut Criterion) {
    let prep = pipeline::prepare(sim::scenario::Scenario::default(), None).unwrap();
    let acq = pipeline::acquire(&prep).unwrap();
    let est = pipeline::estimate(&prep, &acq).unwrap();
    let ct = register::ct_fragments(&prep).unwrap();
    let attenuations = register::attenuations_of(&est.views.images, &est.detections);
    let views = register::registration_views(
        &est.views.geometries,
        &attenuations,
        &[&est.detections[0], &est.detections[1]],
        prep.anatomy.model.shaft_radius_m,
    );
    let pairs = [
        (&est.views.geometries[0], &est.detections[0]),
        (&est.views.geometries[1], &est.detections[1]),
    ];
    // The pipeline's start: the edge method's axes, turned about them to the pins' rotation
    // (which the registered frames keep).
    let t = imaging::triangulate(pairs, prep.method).unwrap();
    let turned = |edge: Isometry3<f64>, pinned: &Isometry3<f64>| {
        let x = edge.rotation.inverse() * (pinned.rotation * Vector3::x());
        let mut out = edge;
        out.rotation *= UnitQuaternion::from_axis_angle(&Vector3::z_axis(), x.y.atan2(x.x));
        out
    };
    let edges = (
        turned(t.proximal.marker_from_fragment(), &est.marker_from_proximal),
        turned(t.distal.marker_from_fragment(), &est.marker_from_distal),
    );
    let mut group = c.benchmark_group("registration_default");
    group.sample_size(10);
    group.bench_function("both_fragments_both_views", |b| {
        b.iter(|| register::register(&ct, black_box(&views), &edges, ViewPoses::Coin).unwrap())
    });
    group.bench_function("ct_resampling_both_fragments", |b| {
        b.iter(|| register::ct_fragments(black_box(&prep)).unwrap())
    });
    let finest = ct.by_level.last().unwrap();
    let g = &views[0].geometry;
    group.bench_function("drr_one_fragment_finest_level", |b| {
        let coarse = imaging::register::drr::coarse_geometry(g, 4);
        b.iter(|| {
            imaging::register::drr::drr(
                &finest[0],
                black_box(&acq.marker_from_proximal),
                &coarse,
                &views[0].pose,
            )
        })
    });
    group.finish();
}

criterion_group!(benches, registration);
criterion_main!(benches);
