//! The femur model: fragment meshes closed and adding up to the intact bone, mass properties
//! against the closed form, the intact pose as the zero of the alignment error, the template
//! target, and the refusals of bad meshes and fractures.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::sync::Arc;

use imaging::TriangleMesh;
use nalgebra::{Isometry3, Point3, Vector3};
use proptest::prelude::*;
use sim::anatomy::{FemurModel, FemurShape, FemurSpec, TemplateSpec};
use sim::{AlignmentError, Anatomy, AnatomyError, AnatomySpec, FemurGeometry, Fracture};

fn gait2392() -> FemurShape {
    FemurShape::gait2392().expect("the built-in femur loads")
}

fn spec(shape: &FemurShape, level: f64, obliquity_deg: f64) -> FemurSpec<'_> {
    FemurSpec {
        shape,
        length_m: 0.45,
        outer_radius_m: 0.0135,
        canal_radius_m: 0.0055,
        level,
        obliquity_rad: obliquity_deg.to_radians(),
        axis_fit_length_m: 0.06,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn fragments_are_closed_and_their_volumes_add_up(level in 0.3f64..0.7, obliquity in -45.0f64..45.0) {
        let shape = gait2392();
        let femur = FemurModel::new(&spec(&shape, level, obliquity)).expect("a shaft fracture cuts the bone");
        prop_assert!(femur.proximal.mesh.is_closed());
        prop_assert!(femur.distal.mesh.is_closed());
        prop_assert!(femur.proximal.canal.is_closed());
        prop_assert!(femur.distal.canal.is_closed());
        let sum = femur.proximal.mesh.volume_m3() + femur.distal.mesh.volume_m3();
        let intact = femur.intact.volume_m3();
        prop_assert!(((sum - intact) / intact).abs() < 1e-9, "sum {} intact {}", sum, intact);
        // Each fragment lies on its side of its anatomical frame's origin, and its canal
        // inside it (the marrow is lighter than the bone it replaces).
        prop_assert!(femur.proximal.mass.p_com.z < 0.0 && femur.distal.mass.p_com.z > 0.0);
        let solid = sim::MassProperties::of_mesh(&femur.distal.mesh, sim::anatomy::CORTICAL_DENSITY_KG_PER_M3);
        prop_assert!(femur.distal.mass.mass_kg < solid.mass_kg);
    }
}

#[test]
fn meshed_cylinder_mass_and_inertia_match_the_closed_form() {
    let (ro, ri, length, level) = (0.0135, 0.0055, 0.45, 0.57);
    let shape = FemurShape::Cylinder;
    let femur = FemurModel::new(&FemurSpec {
        outer_radius_m: ro,
        canal_radius_m: ri,
        ..spec(&shape, level, 0.0)
    })
    .expect("the cylinder builds");
    // The closed form of a hollow cylinder of marrow-filled canal, distal part.
    let l = (1.0 - level) * length;
    let (rho_c, rho_m) = (1900.0, 1000.0);
    let pi = std::f64::consts::PI;
    // The 96-facet prism's area is sin(2 pi / 96) 96 / (2 pi) of the circle's.
    let prism = (std::f64::consts::TAU / 96.0).sin() * 96.0 / std::f64::consts::TAU;
    let outer = rho_c * pi * ro * ro * l * prism;
    let canal_l = 0.999 * l; // the canal stops just short of the far end cap
    let canal = (rho_m - rho_c) * pi * ri * ri * canal_l * prism;
    let mass = outer + canal;
    let d = &femur.distal.mass;
    assert!(
        (d.mass_kg - mass).abs() < 1e-9 * mass,
        "{} vs {}",
        d.mass_kg,
        mass
    );
    let com = (outer * 0.5 * l + canal * 0.5 * canal_l) / mass;
    assert!((d.p_com.z - com).abs() < 1e-9, "{} vs {com}", d.p_com.z);
    // Inertia about the centre of mass: across (x, y) and about the axis (z). The prism's
    // second moment is (1 + cos(2 pi / 96)) / 2 ... of the circle's to first order; compare at
    // 0.1 % (the prism's own difference is 0.07 %).
    let about_axis = 0.5 * outer * ro * ro + 0.5 * canal * ri * ri;
    let across = |m: f64, r: f64, len: f64, z: f64| {
        m * (3.0 * r * r + len * len) / 12.0 + m * (z - com).powi(2)
    };
    let across = across(outer, ro, l, 0.5 * l) + across(canal, ri, canal_l, 0.5 * canal_l);
    let i = d.inertia_about_com_kg_m2;
    assert!(
        ((i[(2, 2)] - about_axis) / about_axis).abs() < 1e-3,
        "{} vs {about_axis}",
        i[(2, 2)]
    );
    assert!(
        ((i[(0, 0)] - across) / across).abs() < 1e-3,
        "{} vs {across}",
        i[(0, 0)]
    );
    assert!(((i[(1, 1)] - across) / across).abs() < 1e-3);
    assert!(i[(0, 1)].abs() < 1e-9 * across && i[(0, 2)].abs() < 1e-9 * across);
}

#[test]
fn the_gait2392_femur_bows_between_its_fragment_frames() {
    let shape = gait2392();
    let femur = FemurModel::new(&spec(&shape, 0.57, 0.0)).expect("builds");
    let t = femur.proximal_from_distal_intact;
    let bend = (t.rotation * Vector3::z())
        .angle(&Vector3::z())
        .to_degrees();
    // The data README measures some 9 degrees of inclination and an anterior bow: the two
    // local axes, 60 mm either side, differ by a few degrees, not zero and not tens.
    assert!((0.5..10.0).contains(&bend), "bend {bend} deg");
    // Scaled to 450 mm from 452.6 mm.
    assert!(
        (femur.scale - 0.45 / 0.452616).abs() < 1e-4,
        "scale {}",
        femur.scale
    );
    // The shaft at mid-length is 20 x 25 mm (data README): a mean radius of 10 to 13 mm.
    assert!(
        (0.009..0.014).contains(&femur.shaft_radius_m),
        "{}",
        femur.shaft_radius_m
    );
}

#[test]
fn intact_pose_gives_zero_error_and_a_known_displacement_reads_back() {
    let shape = gait2392();
    let anatomy = Anatomy::new(&AnatomySpec {
        shape,
        ..AnatomySpec::default()
    })
    .expect("builds");
    let e = anatomy.alignment_error(&anatomy.proximal_from_distal_intact);
    assert!(e.translation_m.abs() < 1e-15 && e.angulation_rad.abs() < 1e-12);
    assert!(e.rotation_rad.abs() < 1e-12 && e.length_m.abs() < 1e-15);
    // A pure axial rotation and a pure lengthening of the distal fragment about its own axis.
    let f = Fracture {
        overlap_m: -0.004,
        translation_m: [0.0, 0.0],
        angulation_rad: [0.0, 0.0],
        rotation_rad: 7f64.to_radians(),
        ..Fracture::default()
    };
    let e = anatomy.alignment_error(&f.displaced(&anatomy.proximal_from_distal_intact));
    assert!((e.rotation_rad.to_degrees() - 7.0).abs() < 1e-9, "{e:?}");
    assert!((e.length_m - 0.004).abs() < 1e-12 && e.translation_m < 1e-12);
    assert!(e.angulation_rad < 1e-12);
    // The straight-bone error is the special case with the identity target.
    let p = Fracture::default().proximal_from_distal();
    assert_eq!(
        AlignmentError::of(&p),
        AlignmentError::against(&p, &Isometry3::identity())
    );
}

#[test]
fn template_target_equals_the_truth_for_the_patients_own_bone() {
    let shape = gait2392();
    let s = spec(&shape, 0.55, 10.0);
    let truth = FemurModel::new(&s)
        .expect("builds")
        .proximal_from_distal_intact;
    let own = FemurModel::template_relation(
        &s,
        &TemplateSpec {
            shape: &shape,
            scale: 1.0,
            extra_bow_rad: 0.0,
        },
    )
    .expect("builds");
    assert!((own.translation.vector - truth.translation.vector).norm() < 1e-12);
    assert!(own.rotation.angle_to(&truth.rotation) < 1e-12);
    // A bowed template moves the target's angle by about the bow.
    let bowed = FemurModel::template_relation(
        &s,
        &TemplateSpec {
            shape: &shape,
            scale: 1.0,
            extra_bow_rad: 3f64.to_radians(),
        },
    )
    .expect("builds");
    let change = bowed.rotation.angle_to(&truth.rotation).to_degrees();
    assert!(
        (2.0..4.0).contains(&change),
        "a 3 deg bow changed the target by {change} deg"
    );
    // The mirror image of the mirror image is the bone itself.
    let FemurShape::Mesh { mesh, origin } = &shape else {
        unreachable!()
    };
    let twice = FemurShape::Mesh {
        mesh: Arc::new(mesh.mirrored_z().mirrored_z()),
        origin: origin.clone(),
    };
    let back = FemurModel::template_relation(
        &s,
        &TemplateSpec {
            shape: &twice,
            scale: 1.0,
            extra_bow_rad: 0.0,
        },
    )
    .expect("builds");
    assert!(back.rotation.angle_to(&truth.rotation) < 1e-12);
}

#[test]
fn bad_meshes_and_fractures_are_refused_with_what_is_wrong() {
    let femur = FemurShape::gait2392().expect("loads");
    let FemurShape::Mesh { mesh, .. } = &femur else {
        unreachable!()
    };
    for (factor, says) in [(1e-3, "0.453 mm"), (1e3, "452.6")] {
        let shape = FemurShape::Mesh {
            mesh: Arc::new(mesh.scaled(factor)),
            origin: "x.stl".into(),
        };
        let err = FemurModel::new(&spec(&shape, 0.5, 0.0)).expect_err("wrong units");
        let text = err.to_string();
        assert!(matches!(err, AnatomyError::Mesh { .. }), "{text}");
        assert!(
            text.contains("x.stl") && text.contains(says) && text.contains("units"),
            "{text}"
        );
    }
    // An open mesh is refused when it is read.
    let mut open = (**mesh).clone();
    open.triangles.pop();
    let mut stl = Vec::new();
    let triangles: Vec<stl_like::Tri> = open
        .triangles
        .iter()
        .map(|t| t.map(|i| open.vertices[i]))
        .collect();
    stl_like::write(&mut stl, &triangles);
    let err = TriangleMesh::from_stl(&stl, "open.stl").expect_err("open");
    assert!(err.to_string().contains("not closed"), "{err}");
    // A fracture plane that misses the bone (a cut at z = 0 of a cylinder moved away).
    let cylinder = TriangleMesh::cylinder(0.0135, 0.01, 0.2, 16, 2);
    assert!(
        cylinder
            .split_by_plane(&Point3::origin(), &Vector3::z())
            .is_err()
    );
    let spec = AnatomySpec {
        femur: FemurGeometry::default(),
        fracture: Fracture {
            level: 0.95,
            ..Fracture::default()
        },
        shape: femur.clone(),
        ..AnatomySpec::default()
    };
    let err = Anatomy::new(&spec).expect_err("level out of the shaft");
    assert!(err.to_string().contains("fracture level"), "{err}");
}

/// A minimal binary STL writer for the tests.
mod stl_like {
    use nalgebra::Point3;
    pub type Tri = [Point3<f64>; 3];
    pub fn write(out: &mut Vec<u8>, triangles: &[Tri]) {
        out.extend_from_slice(&[0u8; 80]);
        out.extend_from_slice(&(triangles.len() as u32).to_le_bytes());
        for t in triangles {
            out.extend_from_slice(&[0u8; 12]);
            for p in t {
                for c in [p.x, p.y, p.z] {
                    out.extend_from_slice(&(c as f32).to_le_bytes());
                }
            }
            out.extend_from_slice(&[0u8; 2]);
        }
    }
}
