//! The allowed range of every number in a scenario file, in the file's units, checked when the
//! file is loaded: one table, so that the loader, the schema and the tests agree.

use crate::scenario::sections::Scenario;

/// The range of one scenario field.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldRange {
    /// The field's path in the file, `section.field` (an array's elements share it).
    pub field: &'static str,
    /// Smallest allowed value, in the field's unit.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// Why this range (what lies outside it).
    pub why: &'static str,
}

/// A scenario value outside its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value}: allowed is {min} to {max} ({why})")]
pub struct OutOfRange {
    /// The field's path, with the element's index for arrays (`carm.view_angles_deg[1]`).
    pub field: String,
    /// The value found.
    pub value: f64,
    /// Smallest allowed.
    pub min: f64,
    /// Largest allowed.
    pub max: f64,
    /// Why.
    pub why: &'static str,
}

const fn range(field: &'static str, min: f64, max: f64, why: &'static str) -> FieldRange {
    FieldRange {
        field,
        min,
        max,
        why,
    }
}

/// Every numeric field of a scenario and its range.
pub const RANGES: &[FieldRange] = &[
    range(
        "fracture.overlap_mm",
        -20.0,
        100.0,
        "a gap of up to 20 mm to a shortening of 100 mm",
    ),
    range(
        "fracture.translation_mm",
        -60.0,
        60.0,
        "within the thigh, across the shaft",
    ),
    range(
        "fracture.angulation_deg",
        -45.0,
        45.0,
        "displacements a closed reduction treats",
    ),
    range(
        "fracture.rotation_deg",
        -90.0,
        90.0,
        "displacements a closed reduction treats",
    ),
    range(
        "fracture.level",
        0.2,
        0.8,
        "the diaphysis, as a fraction of the femur's length",
    ),
    range(
        "fracture.obliquity_deg",
        -60.0,
        60.0,
        "transverse (0) to long oblique, the cut tilted either way (the anatomy's own limit)",
    ),
    range("femur.length_mm", 300.0, 600.0, "adult femora"),
    range(
        "femur.shaft_diameter_mm",
        10.0,
        60.0,
        "adult femoral shafts",
    ),
    range(
        "femur.canal_diameter_mm",
        0.0,
        40.0,
        "a canal inside the shaft",
    ),
    range(
        "femur.thigh_diameter_mm",
        50.0,
        400.0,
        "a thigh inside the rings",
    ),
    range(
        "femur.axis_fit_length_mm",
        20.0,
        150.0,
        "diaphysis each side of the fracture",
    ),
    range(
        "muscles.total_stiffness_n_per_mm",
        0.0,
        100.0,
        "the gait2392 model scaled up to about 12 times",
    ),
    range(
        "muscles.total_pretension_n",
        0.0,
        5000.0,
        "up to ten times the 500 N of a reduction",
    ),
    range(
        "muscles.total_damping_n_s_per_mm",
        0.0,
        10.0,
        "the gait2392 model scaled up to 50 times",
    ),
    range(
        "muscles.tone_scale",
        0.0,
        10.0,
        "relaxed (0) to ten times the default tone",
    ),
    range(
        "carm.source_to_detector_mm",
        500.0,
        2000.0,
        "C-arms and radiography rooms",
    ),
    range(
        "carm.source_to_isocenter_mm",
        200.0,
        1500.0,
        "between the source and the detector",
    ),
    range(
        "carm.pixel_pitch_mm",
        0.05,
        2.0,
        "flat panels and image intensifiers",
    ),
    range("carm.size_px", 16.0, 16384.0, "detector sizes"),
    range(
        "carm.field_of_view_diameter_mm",
        50.0,
        500.0,
        "C-arm fields",
    ),
    range(
        "carm.view_angles_deg",
        -89.0,
        89.0,
        "from face-on; at 90 the coin is edge-on",
    ),
    range(
        "carm.photons_per_pixel",
        0.0,
        1e9,
        "0 (no noise) to any real dose",
    ),
    range("carm.blur_px", 0.0, 10.0, "detector blur, sigma"),
    range(
        "carm.scatter_to_primary",
        0.0,
        5.0,
        "0 (none) to the SPR behind a thick pelvis",
    ),
    range(
        "marker.coin_tilt_deg",
        -45.0,
        45.0,
        "face-on to a coin mounted at 45 deg (imaging::MAX_COIN_TILT_DEG)",
    ),
    range(
        "carm.reported_angle_sigma_deg",
        0.01,
        20.0,
        "an encoder's hundredth of a degree to a readout that says little",
    ),
    range(
        "carm.scatter_sigma_mm",
        5.0,
        300.0,
        "scatter kernels, a few mm to the field's size",
    ),
    range(
        "carm.tube_voltage_kvp",
        40.0,
        150.0,
        "diagnostic tubes; the attenuation tables end at 150 keV",
    ),
    range(
        "carm.filtration_mm_al",
        0.0,
        20.0,
        "none to a heavily filtered beam",
    ),
    range(
        "carm.pincushion_percent",
        0.0,
        30.0,
        "none (a flat panel) to well past a large intensifier's edge",
    ),
    range(
        "carm.s_distortion_deg",
        -10.0,
        10.0,
        "a few degrees of turn at the edge, either way",
    ),
    range(
        "carm.distortion_centre_offset_mm",
        -50.0,
        50.0,
        "within the field's central third",
    ),
    range("carm.grid_pitch_mm", 3.0, 50.0, "calibration plates"),
    range(
        "carm.grid_bead_diameter_mm",
        0.5,
        10.0,
        "steel balls of calibration plates (under 0.7 of the pitch)",
    ),
    range("carm.seed", 0.0, u64::MAX as f64, "any 64-bit seed"),
    range(
        "imaging.ct_voxel_mm",
        0.2,
        3.0,
        "a CT's voxels: 0.2 mm (cone-beam CT) to 3 mm (a thick-slice scan)",
    ),
    range(
        "marker.diameter_mm",
        5.0,
        60.0,
        "coins and calibration discs",
    ),
    range(
        "marker.thickness_mm",
        0.0,
        10.0,
        "coins and calibration discs",
    ),
    range(
        "marker.offset_from_fracture_mm",
        -200.0,
        200.0,
        "inside the field of view's reach",
    ),
    range(
        "robot.swing_rating_n_m",
        1.0,
        10_000.0,
        "motors a robot like this carries",
    ),
    range(
        "robot.extend_rating_n",
        1.0,
        100_000.0,
        "linear actuators a robot like this carries",
    ),
    range("robot.swing_speed_deg_per_s", 0.1, 360.0, "motor speeds"),
    range(
        "robot.extend_speed_mm_per_s",
        0.1,
        1000.0,
        "actuator speeds",
    ),
    range(
        "robot.extend_range_mm",
        -500.0,
        500.0,
        "strokes about the home length",
    ),
    range("robot.ring_radius_mm", 50.0, 500.0, "rings around a thigh"),
    range(
        "pins.distal_positions_mm",
        5.0,
        300.0,
        "along the distal fragment",
    ),
    range(
        "pins.stiffness_n_per_mm",
        0.1,
        1e4,
        "flexible to rigid half-pins",
    ),
    range(
        "pins.proximal_positions_mm",
        5.0,
        300.0,
        "along the proximal fragment",
    ),
    range("pins.direction_deg", -180.0, 180.0, "about the shaft"),
    range("pins.visible_length_mm", 5.0, 200.0, "out of the shaft"),
    range("pins.diameter_mm", 1.0, 10.0, "half-pins"),
    range(
        "plan.max_speed_mm_per_s",
        0.1,
        50.0,
        "safe reduction speeds",
    ),
    range("plan.max_rate_deg_per_s", 0.1, 30.0, "safe reduction rates"),
    range("plan.distraction_margin_mm", 0.0, 50.0, "beyond touching"),
    range("plan.compression_mm", 0.0, 10.0, "past touching"),
    range(
        "plan.sample_rate_hz",
        10.0,
        1000.0,
        "setpoint rates of a servo loop",
    ),
    range(
        "plan.min_inverse_condition",
        0.0,
        1.0,
        "an inverse condition number",
    ),
    range(
        "plan.rotation_error_deg",
        0.0,
        30.0,
        "clinical rotation measurements",
    ),
    range("plan.template_scale", 0.8, 1.2, "contralateral femora"),
    range("plan.template_extra_bow_deg", -10.0, 10.0, "femoral bows"),
    range(
        "plan.max_corrections",
        0.0,
        5.0,
        "corrections after check shots",
    ),
    range(
        "simulation.step_ms",
        0.1,
        10.0,
        "steps the twin is stable and finite with",
    ),
    range(
        "simulation.substeps",
        1.0,
        200.0,
        "solver substeps per step",
    ),
    range(
        "simulation.transient_substeps",
        1.0,
        1000.0,
        "solver substeps per step in a transient",
    ),
    range(
        "simulation.pgs_iterations",
        1.0,
        50.0,
        "solver passes per substep",
    ),
    range("simulation.hold_s", 0.0, 60.0, "a hold that ends"),
    range("simulation.gravity_m_per_s2", -20.0, 20.0, "about one g"),
    range("tolerance.translation_mm", 0.0, 100.0, "a tolerance"),
    range("tolerance.angulation_deg", 0.0, 90.0, "a tolerance"),
    range("tolerance.rotation_deg", 0.0, 90.0, "a tolerance"),
    range("tolerance.length_mm", 0.0, 100.0, "a tolerance"),
    range(
        "fault.at_s",
        0.0,
        3600.0,
        "within an hour of the plan's start",
    ),
    range(
        "fault.step_fraction",
        0.0,
        1.0,
        "from the step's start to its end",
    ),
    range(
        "fault.duration_s",
        0.001,
        3600.0,
        "a step (1 ms) to an hour",
    ),
    range(
        "fault.fraction",
        0.0,
        1.0,
        "none of the rating or stiffness left to all of it",
    ),
    range(
        "fault.offset_mm",
        -50.0,
        50.0,
        "an encoder error within the screw's travel",
    ),
    range(
        "fault.offset_deg",
        -30.0,
        30.0,
        "an encoder error within the swing range",
    ),
    range(
        "fault.drift_mm_per_s",
        -20.0,
        20.0,
        "up to twice a drive's rated speed",
    ),
    range(
        "fault.drift_deg_per_s",
        -20.0,
        20.0,
        "up to twice a drive's rated speed",
    ),
    range(
        "fault.factor",
        0.0,
        10.0,
        "tone switched off to ten times (a severe spasm)",
    ),
    range("fault.ramp_s", 0.0, 60.0, "at once to a minute"),
    range(
        "fault.force_n",
        -2000.0,
        2000.0,
        "a knock up to a person leaning on the ring",
    ),
    range(
        "safety.effort_fraction",
        0.1,
        1.0,
        "a tenth of the rating to the rating",
    ),
    range(
        "safety.tracking_error_mm",
        0.01,
        50.0,
        "above the servo's noise, within the screw's travel",
    ),
    range(
        "safety.tracking_error_deg",
        0.01,
        30.0,
        "above the servo's noise, within the swing range",
    ),
    range(
        "safety.velocity_fraction",
        0.1,
        10.0,
        "a tenth to ten times the rated speed",
    ),
    range(
        "safety.bone_force_fraction",
        0.1,
        1.0,
        "a tenth of the bone-force limit to the limit",
    ),
    range(
        "safety.bone_force_n",
        10.0,
        5000.0,
        "above the fragment's weight, below a femur's strength",
    ),
    range(
        "safety.preflight_margin_fraction",
        0.0,
        1.0,
        "none to twice the pull",
    ),
    range("safety.stop_ramp_ms", 1.0, 1000.0, "a step to a second"),
    range(
        "safety.brake_engage_ms",
        0.0,
        500.0,
        "at once to half a second",
    ),
    range(
        "safety.brake_holding_ratio",
        0.1,
        10.0,
        "a tenth to ten times the drive's rating",
    ),
    range("safety.resume_delay_s", 0.0, 60.0, "at once to a minute"),
    range(
        "safety.run_after_stop_s",
        0.0,
        60.0,
        "the stop itself to a minute after it",
    ),
    range("sensors.seed", 0.0, u64::MAX as f64, "any 64-bit seed"),
    range(
        "sensors.joint_encoder_noise_deg",
        0.0,
        1.0,
        "exact to a resolver",
    ),
    range(
        "sensors.joint_encoder_resolution_deg",
        0.0,
        1.0,
        "to 360 a turn",
    ),
    range(
        "sensors.joint_encoder_noise_mm",
        0.0,
        1.0,
        "exact to a potentiometer",
    ),
    range(
        "sensors.joint_encoder_resolution_mm",
        0.0,
        1.0,
        "to a millimetre",
    ),
    range("sensors.force_noise_n", 0.0, 50.0, "to a tenth of the pull"),
    range(
        "sensors.force_resolution_n",
        0.0,
        10.0,
        "continuous to 10 N",
    ),
    range(
        "sensors.force_model_uncertainty_fraction",
        0.01,
        2.0,
        "the tone known to 1 % to known within a factor of three",
    ),
];

impl Scenario {
    /// Every number of the scenario with its field path (arrays element by element; an
    /// optional field only when given).
    pub fn numbers(&self) -> Vec<(String, &'static str, f64)> {
        let mut out = Vec::new();
        let mut one = |field: &'static str, v: f64| out.push((field.to_string(), field, v));
        let f = &self.fracture;
        one("fracture.overlap_mm", f.overlap_mm);
        one("fracture.rotation_deg", f.rotation_deg);
        one("fracture.level", f.level);
        one("fracture.obliquity_deg", f.obliquity_deg);
        let m = &self.femur;
        one("femur.length_mm", m.length_mm);
        one("femur.shaft_diameter_mm", m.shaft_diameter_mm);
        one("femur.canal_diameter_mm", m.canal_diameter_mm);
        one("femur.thigh_diameter_mm", m.thigh_diameter_mm);
        one("femur.axis_fit_length_mm", m.axis_fit_length_mm);
        let u = &self.muscles;
        one(
            "muscles.total_stiffness_n_per_mm",
            u.total_stiffness_n_per_mm,
        );
        one("muscles.total_pretension_n", u.total_pretension_n);
        one(
            "muscles.total_damping_n_s_per_mm",
            u.total_damping_n_s_per_mm,
        );
        one("muscles.tone_scale", u.tone_scale);
        let c = &self.carm;
        one("carm.source_to_detector_mm", c.source_to_detector_mm);
        one("carm.source_to_isocenter_mm", c.source_to_isocenter_mm);
        one("carm.pixel_pitch_mm", c.pixel_pitch_mm);
        one(
            "carm.field_of_view_diameter_mm",
            c.field_of_view_diameter_mm,
        );
        one("carm.photons_per_pixel", c.photons_per_pixel);
        one("carm.blur_px", c.blur_px);
        one("carm.scatter_to_primary", c.scatter_to_primary);
        one("carm.scatter_sigma_mm", c.scatter_sigma_mm);
        one("carm.reported_angle_sigma_deg", c.reported_angle_sigma_deg);
        one("carm.tube_voltage_kvp", c.tube_voltage_kvp);
        one("carm.filtration_mm_al", c.filtration_mm_al);
        one("carm.pincushion_percent", c.pincushion_percent);
        one("carm.s_distortion_deg", c.s_distortion_deg);
        one("carm.grid_pitch_mm", c.grid_pitch_mm);
        one("carm.grid_bead_diameter_mm", c.grid_bead_diameter_mm);
        one("carm.seed", c.seed as f64);
        let k = &self.marker;
        one("imaging.ct_voxel_mm", self.imaging.ct_voxel_mm);
        one("marker.diameter_mm", k.diameter_mm);
        one("marker.thickness_mm", k.thickness_mm);
        one("marker.coin_tilt_deg", k.coin_tilt_deg);
        let r = &self.robot;
        for (field, v) in [
            ("robot.swing_rating_n_m", r.swing_rating_n_m),
            ("robot.extend_rating_n", r.extend_rating_n),
            ("robot.swing_speed_deg_per_s", r.swing_speed_deg_per_s),
            ("robot.extend_speed_mm_per_s", r.extend_speed_mm_per_s),
            ("robot.ring_radius_mm", r.ring_radius_mm),
        ] {
            if let Some(v) = v {
                one(field, v);
            }
        }
        let p = &self.pins;
        one("pins.stiffness_n_per_mm", p.stiffness_n_per_mm);
        one("pins.direction_deg", p.direction_deg);
        one("pins.visible_length_mm", p.visible_length_mm);
        one("pins.diameter_mm", p.diameter_mm);
        let l = &self.plan;
        one("plan.max_speed_mm_per_s", l.max_speed_mm_per_s);
        one("plan.max_rate_deg_per_s", l.max_rate_deg_per_s);
        one("plan.distraction_margin_mm", l.distraction_margin_mm);
        one("plan.compression_mm", l.compression_mm);
        one("plan.sample_rate_hz", l.sample_rate_hz);
        one("plan.min_inverse_condition", l.min_inverse_condition);
        one("plan.rotation_error_deg", l.rotation_error_deg);
        one("plan.template_scale", l.template_scale);
        one("plan.template_extra_bow_deg", l.template_extra_bow_deg);
        one("plan.max_corrections", f64::from(l.max_corrections));
        let s = &self.simulation;
        one("simulation.step_ms", s.step_ms);
        one(
            "simulation.substeps",
            s.substeps(self.pins.compliant) as f64,
        );
        one(
            "simulation.transient_substeps",
            s.transient_substeps(self.pins.compliant) as f64,
        );
        one("simulation.pgs_iterations", s.pgs_iterations() as f64);
        one("simulation.hold_s", s.hold_s);
        let t = &self.tolerance;
        one("tolerance.translation_mm", t.translation_mm);
        one("tolerance.angulation_deg", t.angulation_deg);
        one("tolerance.rotation_deg", t.rotation_deg);
        one("tolerance.length_mm", t.length_mm);
        let y = &self.safety;
        one("safety.effort_fraction", y.effort_fraction);
        one("safety.tracking_error_mm", y.tracking_error_mm);
        one("safety.tracking_error_deg", y.tracking_error_deg);
        one("safety.velocity_fraction", y.velocity_fraction);
        one("safety.bone_force_n", y.bone_force_n);
        one("safety.bone_force_fraction", y.bone_force_fraction);
        one(
            "safety.preflight_margin_fraction",
            y.preflight_margin_fraction,
        );
        one("safety.stop_ramp_ms", y.stop_ramp_ms);
        one("safety.brake_engage_ms", y.brake_engage_ms);
        one("safety.brake_holding_ratio", y.brake_holding_ratio);
        one("safety.resume_delay_s", y.resume_delay_s);
        one("safety.run_after_stop_s", y.run_after_stop_s);
        let z = &self.sensors;
        one("sensors.seed", z.seed as f64);
        one("sensors.joint_encoder_noise_deg", z.joint_encoder_noise_deg);
        one(
            "sensors.joint_encoder_resolution_deg",
            z.joint_encoder_resolution_deg,
        );
        one("sensors.joint_encoder_noise_mm", z.joint_encoder_noise_mm);
        one(
            "sensors.joint_encoder_resolution_mm",
            z.joint_encoder_resolution_mm,
        );
        one("sensors.force_noise_n", z.force_noise_n);
        one("sensors.force_resolution_n", z.force_resolution_n);
        one(
            "sensors.force_model_uncertainty_fraction",
            z.force_model_uncertainty_fraction,
        );
        for (k, e) in self.faults.iter().enumerate() {
            let mut entry = |field: &'static str, key: &str, v: Option<f64>| {
                if let Some(v) = v {
                    out.push((format!("fault[{k}].{key}"), field, v));
                }
            };
            entry("fault.at_s", "at_s", e.at_s);
            entry("fault.step_fraction", "step_fraction", e.step_fraction);
            entry("fault.duration_s", "duration_s", e.duration_s);
            entry("fault.fraction", "fraction", e.fraction);
            entry("fault.offset_mm", "offset_mm", e.offset_mm);
            entry("fault.offset_deg", "offset_deg", e.offset_deg);
            entry("fault.drift_mm_per_s", "drift_mm_per_s", e.drift_mm_per_s);
            entry(
                "fault.drift_deg_per_s",
                "drift_deg_per_s",
                e.drift_deg_per_s,
            );
            entry("fault.factor", "factor", e.factor);
            entry("fault.ramp_s", "ramp_s", e.ramp_s);
            for (i, v) in e.force_n.iter().flatten().enumerate() {
                out.push((format!("fault[{k}].force_n[{i}]"), "fault.force_n", *v));
            }
        }
        let mut many = |field: &'static str, values: &[f64]| {
            for (k, &v) in values.iter().enumerate() {
                out.push((format!("{field}[{k}]"), field, v));
            }
        };
        many("fracture.translation_mm", &f.translation_mm);
        many("fracture.angulation_deg", &f.angulation_deg);
        many("carm.size_px", &c.size_px.map(f64::from));
        many("carm.view_angles_deg", &c.view_angles_deg);
        many(
            "carm.distortion_centre_offset_mm",
            &c.distortion_centre_offset_mm,
        );
        many("marker.offset_from_fracture_mm", &k.offset_from_fracture_mm);
        if let Some(range) = r.extend_range_mm {
            many("robot.extend_range_mm", &range);
        }
        many("pins.distal_positions_mm", &p.distal_positions_mm);
        many("pins.proximal_positions_mm", &p.proximal_positions_mm);
        many("simulation.gravity_m_per_s2", &s.gravity_m_per_s2);
        out
    }

    /// The first number outside its range (NaN and infinities are outside every range).
    pub fn out_of_range(&self) -> Option<OutOfRange> {
        self.numbers().into_iter().find_map(|(path, field, value)| {
            let r = RANGES.iter().find(|r| r.field == field)?;
            (!(value.is_finite() && (r.min..=r.max).contains(&value))).then_some(OutOfRange {
                field: path,
                value,
                min: r.min,
                max: r.max,
                why: r.why,
            })
        })
    }
}

#[cfg(test)]
#[path = "ranges_tests.rs"]
mod tests;
