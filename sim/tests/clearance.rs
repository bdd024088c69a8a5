//! The distraction the path needs: the faces' least gap against hand values, and the planner's
//! lift checked against the fragments' own meshes (the pre-flight interpenetration check),
//! which the face model never sees.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use robot_model::RobotModel;
use sim::{
    Anatomy, AnatomySpec, CheckKind, CheckOptions, CheckWorkspace, Faces, Fracture, Plan,
    PlanInput, PlanOptions, check_plan,
};

const R: f64 = 0.0145;

fn oblique(obliquity_deg: f64) -> Faces {
    Faces {
        normal_in_proximal: UnitQuaternion::from_axis_angle(
            &Vector3::x_axis(),
            obliquity_deg.to_radians(),
        ) * Vector3::z(),
        radius_m: R,
    }
}

fn at(x: f64, y: f64, z: f64, turn_deg: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn_deg.to_radians()),
    )
}

#[test]
fn parallel_oblique_faces_are_apart_by_the_lift_less_the_slope_times_the_offset() {
    // Faces 30 deg oblique about x rise along +y by tan 30 deg per metre. With the distal
    // fragment 20 mm along +y and 15 mm up, its face is parallel to the proximal one and below
    // it by 20 mm x tan 30 deg over the overlap: the gap is 15 - 11.547 = 3.453 mm everywhere.
    let faces = oblique(30.0);
    let t = 30f64.to_radians().tan();
    let gap = faces.least_gap_m(&at(0.0, 0.020, 0.015, 0.0)).unwrap();
    assert!((gap - (0.015 - 0.020 * t)).abs() < 1e-12, "{gap}");
    // From the other side it is above by as much.
    let gap = faces.least_gap_m(&at(0.0, -0.020, 0.015, 0.0)).unwrap();
    assert!((gap - (0.015 + 0.020 * t)).abs() < 1e-12, "{gap}");
    // Across the slope (along x) the gap is the lift.
    let gap = faces.least_gap_m(&at(0.020, 0.0, 0.015, 0.0)).unwrap();
    assert!((gap - 0.015).abs() < 1e-12, "{gap}");
    // Two radii and more apart the faces do not overlap.
    assert_eq!(
        faces.least_gap_m(&at(0.0, 2.0 * R + 1e-4, 0.015, 0.0)),
        None
    );
    assert!((faces.reach_m() - R * t).abs() < 1e-15);
}

#[test]
fn an_axially_turned_oblique_face_dips_by_twice_its_reach_times_the_half_angle_sine() {
    // Coaxial, the distal face turned by gamma about the axis: a rim point at azimuth phi sits
    // at z + r tan(theta) (sin phi - sin(phi + gamma)) over the proximal face, least
    // z - 2 r tan(theta) sin(gamma / 2).
    for (obliquity, gamma) in [(30.0, 25.0), (-20.0, -12.0), (10.0, 90.0)] {
        let faces = oblique(obliquity);
        let gap = faces.least_gap_m(&at(0.0, 0.0, 0.01, gamma)).unwrap();
        let dip = 2.0
            * R
            * f64::tan(f64::to_radians(obliquity)).abs()
            * (gamma / 2.0f64).to_radians().sin().abs();
        let hand = 0.01 - dip;
        // The rim is sampled every degree: the least sample is above the least by at most the
        // dip times 1 - cos(0.5 deg).
        let sampling = dip * (1.0 - 0.5f64.to_radians().cos()) + 1e-15;
        assert!(
            gap >= hand - 1e-15 && gap - hand <= sampling,
            "{obliquity} {gamma}: {gap} against {hand}"
        );
    }
}

fn model() -> RobotModel {
    RobotModel::robossis().unwrap()
}

fn anatomy(fracture: Fracture) -> Anatomy {
    Anatomy::new(&AnatomySpec {
        fracture,
        ..AnatomySpec::default()
    })
    .unwrap()
}

/// The same on the built-in gait2392 femur's mesh, whose section is neither round nor centred
/// on the fitted axis.
fn anatomy_on_mesh(fracture: Fracture) -> Anatomy {
    Anatomy::new(&AnatomySpec {
        fracture,
        shape: sim::FemurShape::gait2392().unwrap(),
        ..AnatomySpec::default()
    })
    .unwrap()
}

fn faces_of(a: &Anatomy) -> Faces {
    Faces {
        normal_in_proximal: a.fracture.plane_normal(),
        radius_m: a.model.face_extent_m,
    }
}

fn plan(m: &RobotModel, a: &Anatomy, margin_m: f64) -> Plan {
    let input = PlanInput {
        marker_from_proximal: a.base_from_proximal,
        marker_from_distal: a.base_from_proximal * a.proximal_from_distal_start,
        base_from_marker: Isometry3::identity(),
        base_from_ring_start: m.base_from_ring_home,
        proximal_from_distal_target: a.proximal_from_distal_intact,
    };
    let options = PlanOptions {
        distraction_margin_m: margin_m,
        faces: faces_of(a),
        ..PlanOptions::default()
    };
    Plan::new(m, &input, &options).unwrap()
}

/// The deepest interpenetration of the fragments' meshes along the plan, m (0: none), in the
/// steps `in_step` accepts (by name).
fn mesh_penetration_in(
    m: &RobotModel,
    a: &Anatomy,
    plan: &Plan,
    in_step: impl Fn(&str) -> bool,
) -> f64 {
    let options = CheckOptions {
        all_violations: true,
        ..CheckOptions::default()
    };
    let report = check_plan(m, a, plan, &options, &mut CheckWorkspace::default());
    report
        .violations
        .iter()
        .filter(|v| v.check == CheckKind::Interpenetration && in_step(v.step))
        .map(|v| v.value)
        .fold(0.0, f64::max)
}

/// The deepest interpenetration of the fragments' meshes along the whole plan, m (0: none).
fn mesh_penetration(m: &RobotModel, a: &Anatomy, plan: &Plan) -> f64 {
    mesh_penetration_in(m, a, plan, |_| true)
}

fn lift(plan: &Plan) -> f64 {
    plan.steps[0].translation_m.z
}

#[test]
fn the_lift_is_the_margin_from_the_downhill_side_and_both_reaches_from_the_uphill_side() {
    // Side by side 31 mm along +y, 12 mm overlapping, 30 deg oblique. Coming in from +y, the
    // distal face's low rim passes over the proximal face's high rim: the ends part by the
    // margin and both reaches. Mirrored (-30 deg), the distal fragment comes in from the low
    // side and the ends part by the margin alone. Both pass the meshes' check with 1 mm kept.
    let m = model();
    let margin = 0.001;
    for (obliquity_deg, both_reaches) in [(30.0, true), (-30.0, false)] {
        let a = anatomy(Fracture {
            overlap_m: 0.012,
            translation_m: [0.0, 0.031],
            angulation_rad: [0.0, 0.0],
            rotation_rad: 0.0,
            obliquity_rad: f64::to_radians(obliquity_deg),
            ..Fracture::default()
        });
        let p = plan(&m, &a, margin);
        let start = a.proximal_from_distal_start.translation.z;
        let reach = faces_of(&a).reach_m();
        let expected = margin - start + if both_reaches { 2.0 * reach } else { 0.0 };
        // Poses are sampled 0.12 mm apart across the slope's entry: within 0.12 x tan 30 deg.
        assert!(
            lift(&p) <= expected + 1e-9 && lift(&p) >= expected - 0.12e-3 * 0.58,
            "{obliquity_deg}: lift {} mm against {} mm",
            lift(&p) * 1e3,
            expected * 1e3
        );
        assert_eq!(mesh_penetration(&m, &a, &p), 0.0, "{obliquity_deg}");
    }
}

#[test]
fn regression_the_distraction_parted_oblique_ends_by_both_reaches_whatever_the_path() {
    // The 200-case Monte Carlo's plans from the true poses: 180 pulled past the monitor's
    // 540 N bone-force trip level in the distraction, which parted every oblique fracture's
    // ends by the margin and both faces' reach (up to 16 mm more stretch). A distal fragment
    // that comes in from the slope's low side needs none of it.
    let m = model();
    let a = anatomy(Fracture {
        overlap_m: 0.02,
        translation_m: [0.0, 0.03],
        angulation_rad: [0.0, 0.0],
        rotation_rad: 0.0,
        obliquity_rad: (-25f64).to_radians(),
        ..Fracture::default()
    });
    let p = plan(&m, &a, 0.010);
    let start = a.proximal_from_distal_start.translation.z;
    assert!((lift(&p) - (0.010 - start)).abs() < 1e-9, "{}", lift(&p));
    assert!(lift(&p) < 0.010 - start + faces_of(&a).reach_m());
}

fn surgeons_fracture() -> impl Strategy<Value = Fracture> {
    // The Monte Carlo's ranges, and the apposed ones: shortening up to 40 mm, the fragments
    // side by side or over each other, 30 deg either way of obliquity, 25 of malrotation.
    (
        0.0..0.040f64,
        -0.015..0.015f64,
        -0.040..0.040f64,
        prop::array::uniform2(-8f64.to_radians()..8f64.to_radians()),
        -25f64.to_radians()..25f64.to_radians(),
        -30f64.to_radians()..30f64.to_radians(),
    )
        .prop_map(
            |(overlap_m, tx, ty, angulation_rad, rotation_rad, obliquity_rad)| Fracture {
                overlap_m,
                translation_m: [tx, ty],
                angulation_rad,
                rotation_rad,
                obliquity_rad,
                ..Fracture::default()
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn the_gait2392_meshes_keep_apart_along_every_path_at_a_millimetre_of_clearance(
        fracture in surgeons_fracture()
    ) {
        let m = model();
        let a = anatomy_on_mesh(fracture);
        // Only starts a leg can have: shafts that intersect at the start (side by side closer
        // than a diameter and overlapping) are not the planner's doing.
        prop_assume!(a.penetration_m(&a.proximal_from_distal_start, 0.1) == 0.0);
        let p = plan(&m, &a, 0.001);
        // The lift keeps the faces apart while steps 2 to 4 move the fragment across. The
        // distraction itself runs along the proximal axis, and fragments lying side by side
        // can meet in it; that is left to the pre-flight check, which refuses the plan
        // (`regression_side_by_side_angulated_fragments_meet_in_the_distraction_and_the_check_refuses_it`).
        let depth = mesh_penetration_in(&m, &a, &p, |step| step != "distract");
        prop_assert!(depth == 0.0, "meshes interpenetrate by {:.3} mm", depth * 1e3);
        // Never more than the worst path's lift (both reaches), plus the rim's dip in a
        // turn about the distal end while the faces overlap.
        let start = a.proximal_from_distal_start.translation.z;
        let worst = (0.001 - start).max(0.0) + 2.0 * faces_of(&a).reach_m()
            + a.model.face_extent_m * 8f64.to_radians().hypot(8f64.to_radians()).sin();
        prop_assert!(lift(&p) <= worst + 1e-9, "lift {} mm, worst {} mm", lift(&p) * 1e3, worst * 1e3);
    }
}

#[test]
fn regression_side_by_side_angulated_fragments_meet_in_the_distraction_and_the_check_refuses_it() {
    // Found by the property test above (seed in clearance.proptest-regressions): fragments side
    // by side 22 mm apart and 25 mm overlapping, the distal one angulated 7.3 deg and cut 25 deg
    // oblique. Step 1 distracts along the proximal axis; the tilted distal shaft closes on the
    // proximal one as it goes, and the meshes meet 0.1 mm deep some 4 s in. The planner does not
    // yet part side-by-side fragments before it distracts (open); the pre-flight check must
    // refuse the plan, which it does on the meshes.
    let fracture = Fracture {
        overlap_m: 0.024561433753281202,
        translation_m: [0.004572459278934283, -0.02170831919314027],
        angulation_rad: [0.12680748970400074, 0.033795188706316],
        rotation_rad: -0.11032239326344978,
        level: 0.57,
        obliquity_rad: 0.4331291247559851,
    };
    let m = model();
    let a = anatomy_on_mesh(fracture);
    assert_eq!(a.penetration_m(&a.proximal_from_distal_start, 0.1), 0.0);
    let p = plan(&m, &a, 0.001);
    let in_distraction = mesh_penetration_in(&m, &a, &p, |step| step == "distract");
    assert!(
        in_distraction > CheckOptions::default().penetration_tolerance_m,
        "the distraction's interpenetration, {in_distraction} m, is past the check's limit"
    );
    assert_eq!(
        mesh_penetration_in(&m, &a, &p, |step| step != "distract"),
        0.0
    );
}
