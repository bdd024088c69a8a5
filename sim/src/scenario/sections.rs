//! Scenario files: serde types with units in the field names, every field defaulted, unknown
//! fields refused. Parsing (TOML) and error reporting live in the root crate; this module turns a
//! scenario into the SI models of the pipeline.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::anatomy::fracture::Fracture;
use crate::anatomy::model::{AnatomySpec, FemurGeometry};
use crate::anatomy::muscles::MuscleSpec;
use crate::scenario::femur_section::FemurSection;
use crate::scenario::imaging_section::ImagingSection;

/// A whole scenario. Every section may be left out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// What the scenario shows (free text).
    pub description: String,
    /// The fracture.
    pub fracture: FractureSection,
    /// The femur.
    pub femur: FemurSection,
    /// Muscle tone.
    pub muscles: MusclesSection,
    /// Where the two views come from.
    pub acquisition: AcquisitionSection,
    /// The C-arm and its two views.
    pub carm: CarmSection,
    /// The coin marker.
    pub marker: MarkerSection,
    /// How the fragments' poses are found in the views.
    pub imaging: ImagingSection,
    /// The robot.
    pub robot: RobotSection,
    /// The distal half-pins.
    pub pins: PinsSection,
    /// The reduction plan.
    pub plan: PlanSection,
    /// The physics twin.
    pub simulation: SimulationSection,
    /// What counts as a successful reduction.
    pub tolerance: ToleranceSection,
    /// Where results go.
    pub outputs: OutputsSection,
    /// The safety monitor.
    pub safety: crate::twin::spec::SafetySection,
    /// The sensors beside each drive's own encoder and effort.
    pub sensors: crate::twin::sensors::SensorsSection,
    /// Faults injected into the run (`[[fault]]`, none by default).
    #[serde(rename = "fault")]
    pub faults: Vec<crate::twin::spec::FaultEntry>,
}

/// Where the two views come from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ViewSource {
    /// Rendered from the scenario (default).
    #[default]
    Render,
    /// Read from `acquisition.views`: the user's own images (PNG with its JSON sidecar, or
    /// DICOM), or renders from another simulator.
    Files,
}

/// `[acquisition]`: where the two views come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct AcquisitionSection {
    /// `"render"` (default): rendered from the scenario; `"files"`: read from `views`.
    pub source: ViewSource,
    /// With `source = "files"`: the two views' files, relative to the scenario file (a 16-bit
    /// transmission PNG with its sidecar `<image>.json`, or a DICOM). The twin's truth stays
    /// the scenario's: its final error means something only for views of the scenario's own
    /// fracture (a render of it by another simulator); for other views read the plan, the
    /// forces and the alignment's bound.
    pub views: Vec<String>,
    /// The fragments' meshes as segmented from the patient's CT, `[PROXIMAL, DISTAL]` (closed
    /// STL surfaces in mm, in the CT's patient coordinates, DICOM LPS: x to the patient's left,
    /// y posterior, z superior), relative to the scenario file; read by the registration
    /// (`imaging.method = "registration"`) in place of the scenario's fragments resampled as a
    /// CT. Each one's anatomical frame is fitted on it and its turn about the axis searched in
    /// the views. Left out: the scenario's fragments.
    pub fragment_meshes: Vec<String>,
}

/// `[robot]`: the URDF and overrides of its values (left out: the URDF's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    /// URDF file, relative to the scenario file (default: the built-in urdf/robossis.urdf).
    pub urdf: Option<String>,
    /// Rating of every swing actuator, N m (URDF: 80).
    pub swing_rating_n_m: Option<f64>,
    /// Rating of every extend actuator, N (URDF: 1500).
    pub extend_rating_n: Option<f64>,
    /// Speed rating of every swing actuator, deg/s (URDF: 10).
    pub swing_speed_deg_per_s: Option<f64>,
    /// Speed rating of every extend actuator, mm/s (URDF: 10).
    pub extend_speed_mm_per_s: Option<f64>,
    /// Stroke of every extend joint from its home length, [lower, upper] mm (URDF: -80, 140).
    pub extend_range_mm: Option<[f64; 2]>,
    /// Radius of both rings (universal joints and ball centres from the ring axis), mm (URDF:
    /// 200); the rings keep their cross-section.
    pub ring_radius_mm: Option<f64>,
}

impl RobotSection {
    /// The overrides in SI units, or which field is out of range and what is allowed.
    pub fn overrides(&self) -> Result<robot_model::RobotOverrides, String> {
        let positive = |field: &str, v: Option<f64>, scale: f64| match v {
            Some(x) if !(x.is_finite() && x > 0.0) => {
                Err(format!("robot.{field} = {x}: must be a number > 0"))
            }
            other => Ok(other.map(|x| x * scale)),
        };
        if let Some([lower, upper]) = self.extend_range_mm
            && !(lower.is_finite() && upper.is_finite() && lower < 0.0 && upper > 0.0)
        {
            return Err(format!(
                "robot.extend_range_mm = [{lower}, {upper}]: must be [lower, upper] with lower < 0 < upper (home inside the stroke)"
            ));
        }
        Ok(robot_model::RobotOverrides {
            swing_rating_n_m: positive("swing_rating_n_m", self.swing_rating_n_m, 1.0)?,
            extend_rating_n: positive("extend_rating_n", self.extend_rating_n, 1.0)?,
            swing_speed_rad_per_s: positive(
                "swing_speed_deg_per_s",
                self.swing_speed_deg_per_s,
                1f64.to_radians(),
            )?,
            extend_speed_m_per_s: positive(
                "extend_speed_mm_per_s",
                self.extend_speed_mm_per_s,
                1e-3,
            )?,
            extend_range_m: self.extend_range_mm.map(|[a, b]| [a * 1e-3, b * 1e-3]),
            ring_radius_m: positive("ring_radius_mm", self.ring_radius_mm, 1e-3)?,
        })
    }
}

/// `[pins]`: the half-pins of the distal fragment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PinsSection {
    /// Where each pin enters the bone: distance from the fracture end, mm (default 35, 70: in the
    /// field of view).
    pub distal_positions_mm: Vec<f64>,
    /// Each pin's lateral bending stiffness, N/mm (default 18: 5 mm steel, 100 mm free).
    pub stiffness_n_per_mm: f64,
    /// Simulate the pins' bending (default false: rigid pins).
    pub compliant: bool,
    /// Show the pins in the X-rays (default true), both fragments' (the distal ones at
    /// `distal_positions_mm`, the proximal at `proximal_positions_mm`); only those inside the
    /// field of view are seen, so put them within about 70 mm of the fracture.
    pub in_view: bool,
    /// Where the proximal pins enter: distance from the fracture end, mm (default 30, 75: in the
    /// field of view, above and below the coin's level, 50 mm proximal).
    pub proximal_positions_mm: Vec<f64>,
    /// Direction of every pin across its shaft, about the shaft from anterior towards lateral,
    /// deg, the same in each fragment's own frame (default 30).
    pub direction_deg: f64,
    /// Length of the pins from the shaft axis to their free end, mm (default 45).
    pub visible_length_mm: f64,
    /// Pin diameter, mm (default 5).
    pub diameter_mm: f64,
}

impl Default for PinsSection {
    fn default() -> Self {
        Self {
            distal_positions_mm: vec![35.0, 70.0],
            stiffness_n_per_mm: 18.0,
            compliant: false,
            in_view: true,
            proximal_positions_mm: vec![30.0, 75.0],
            direction_deg: 30.0,
            visible_length_mm: 45.0,
            diameter_mm: 5.0,
        }
    }
}

impl PinsSection {
    /// A pin's direction across its shaft in its fragment's frame (unit, z = 0).
    pub fn direction_in_fragment(&self) -> Vector3<f64> {
        let a = self.direction_deg.to_radians();
        Vector3::new(a.cos(), a.sin(), 0.0)
    }
}

/// How the shaft axes are triangulated.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum TriangulationChoice {
    /// Back-projected planes through each view's source, from the coin fit (default).
    #[default]
    Perspective,
    /// The paper's parallel-projection equations.
    Paper,
}

/// The C-arm's projection.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ProjectionChoice {
    /// Cone beam from a point source (default).
    #[default]
    Perspective,
    /// Parallel rays (the paper's assumption).
    Parallel,
}

/// The X-ray beam's spectrum.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum SpectrumChoice {
    /// One effective energy, 60 keV (default; DESIGN §5): no beam hardening.
    #[default]
    Monochromatic,
    /// A tungsten tube's bremsstrahlung at `carm.tube_voltage_kvp` through
    /// `carm.filtration_mm_al`: beam hardening.
    Tube,
}

/// Whether the C-arm reports its own angle with each view.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum AngleReadout {
    /// Each view carries the C-arm's reading of its angle (the true angle plus a Gaussian error
    /// of `carm.reported_angle_sigma_deg`; default): a prior on the coin's reading, and the
    /// angle of a view at face-on, where the coin cannot give it.
    #[default]
    Reported,
    /// The coin alone gives each view's angle (each view at least 1 deg from face-on).
    None,
}

/// What is done about an image intensifier's distortion.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum DistortionCorrection {
    /// A calibration-grid shot; the distortion fitted to its beads is undone in both views
    /// before detection (default).
    #[default]
    Grid,
    /// None: detection sees the views as the intensifier gave them (to measure what the
    /// distortion costs).
    Uncorrected,
}

/// Where the axial rotation of the fragments comes from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum RotationSource {
    /// From the images (default): the half-pins where both views show a pin of each fragment
    /// (`pins.in_view`), the bone's own registration where they are out of view or not paired
    /// across the views (the edge method cannot read it from the bone, so it needs the pins).
    #[default]
    Images,
    /// From the half-pins in both views (needs `pins.in_view`).
    Pins,
    /// From the bone itself: the registration's rotation about the axis (needs
    /// `imaging.method = "registration"`).
    Bone,
    /// Measured outside the images (the clinical methods), as the true rotation plus
    /// `rotation_error_deg`.
    Clinical,
    /// Not at all: each fragment is taken to face the way the patient lies.
    None,
}

/// What the axial rotation is read from, once the scenario's choices are known.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationReading {
    /// The half-pins' directions in both views.
    Pins,
    /// The bone's registration.
    Bone,
    /// The true relative rotation plus the stated error.
    Clinical,
    /// The patient's position: each fragment's anterior towards the fixed ring's open side.
    PatientPosition,
}

impl RotationSource {
    /// What this source reads with the pins in view or not, before the images are seen (with
    /// the pins in view, `Images` reads the pins; the estimate falls back to the bone where
    /// the views do not pair a pin of each fragment).
    pub fn reading(self, pins_in_view: bool) -> RotationReading {
        match self {
            RotationSource::Images if pins_in_view => RotationReading::Pins,
            RotationSource::Images | RotationSource::Bone => RotationReading::Bone,
            RotationSource::Pins => RotationReading::Pins,
            RotationSource::Clinical => RotationReading::Clinical,
            RotationSource::None => RotationReading::PatientPosition,
        }
    }
}

/// What the plan aligns the fragments to.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum PlanTarget {
    /// The intact relation of the two local shaft axes, from a template femur (default).
    #[default]
    Template,
    /// The paper's assumption: the two local axes coaxial.
    Coaxial,
}

/// `[plan]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PlanSection {
    /// Peak translational speed of the fragment, mm/s (default 5).
    pub max_speed_mm_per_s: f64,
    /// Peak rotational speed of the fragment, deg/s (default 2).
    pub max_rate_deg_per_s: f64,
    /// The gap the distraction keeps between the fracture faces, along the shaft, wherever they
    /// overlap across it while the distal fragment moves across, mm (default 10). An oblique
    /// fracture's ends part by more where the path climbs its slope. Where the muscles' pull
    /// at this gap passes the monitor's bone-force trip level, the plan keeps the faces less
    /// far apart, down to the least that the tolerance's pose error could take up.
    pub distraction_margin_mm: f64,
    /// Compression at the end, mm (default 0).
    pub compression_mm: f64,
    /// Setpoint sample rate, Hz (default 100, 10 to 1000).
    pub sample_rate_hz: f64,
    /// `"perspective"` (default) or `"paper"`.
    pub triangulation: TriangulationChoice,
    /// Refuse samples conditioned worse than this inverse condition number (default 0.05).
    pub min_inverse_condition: f64,
    /// Where the axial rotation comes from: `"pins"` (default), `"clinical"` or `"none"`.
    pub rotation_from: RotationSource,
    /// Error of the clinical rotation measurement, deg (default 5: the clinical methods, the
    /// cortical step and diameter difference signs and the lesser trochanter's shape, are
    /// reported good to about 5 deg; Krettek et al., Injury 29 Suppl 3, 1998).
    pub rotation_error_deg: f64,
    /// `"template"` (default) or `"coaxial"`.
    pub target: PlanTarget,
    /// The template femur for `target = "template"`: a mesh of the contralateral (left)
    /// femur, in the OpenSim frame, which is mirrored (default: the scenario's own femur
    /// mirrored twice, i.e. the patient's own intact shape).
    pub template_mesh: Option<String>,
    /// Scale of the template relative to the patient's femur length (default 1, 0.8 to 1.2).
    pub template_scale: f64,
    /// Anterior bow added to the template, deg: a parabolic bend whose axis turns by this
    /// angle over the axis-fit length either side of the fracture (default 0, -10 to 10).
    pub template_extra_bow_deg: f64,
    /// Take two check views at the fragments' actual poses after the plan (and after each
    /// correction), through the same acquisition and imaging method, and correct when they
    /// show the reduction beyond the tolerance (default true).
    pub check_shots: bool,
    /// Corrections allowed after check shots that show the reduction beyond the tolerance
    /// (default 2, 0 to 5).
    pub max_corrections: u32,
}

impl Default for PlanSection {
    fn default() -> Self {
        Self {
            max_speed_mm_per_s: 5.0,
            max_rate_deg_per_s: 2.0,
            distraction_margin_mm: 10.0,
            compression_mm: 0.0,
            sample_rate_hz: 100.0,
            triangulation: TriangulationChoice::default(),
            min_inverse_condition: 0.05,
            rotation_from: RotationSource::default(),
            rotation_error_deg: 5.0,
            target: PlanTarget::default(),
            template_mesh: None,
            template_scale: 1.0,
            template_extra_bow_deg: 0.0,
            check_shots: true,
            max_corrections: 2,
        }
    }
}

/// `[simulation]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSection {
    /// How the arms are modelled: "multibody" (default: reduced coordinates, the drives'
    /// efforts applied by the plant) or "impulse" (every joint a constraint, rapier's motors as
    /// the drives; about 7x slower, kept as the second model it was checked against).
    pub arms: crate::twin::model::ArmFormulation,
    /// Fixed step, ms (default 2).
    pub step_ms: f64,
    /// Solver substeps per step (default by `arms`: 2 multibody, 4 with compliant pins; 20
    /// impulse).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub substeps: Option<usize>,
    /// Solver substeps of a step in a transient: a drive's effort jumping, or the load
    /// changing, by over 1 % of a rating (default by `arms`: 80 multibody, where a servo's
    /// response to a jump is within 0.6 % of its limit; impulse arms take every step at
    /// `substeps`; 1 to 1000, and fewer than `substeps` means `substeps`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transient_substeps: Option<usize>,
    /// Projected Gauss-Seidel passes per substep (default by `arms`: 2 impulse, 4 multibody; 1
    /// to 50): one leaves the ball closures unconverged under a high muscle load (the MuJoCo
    /// cross-check shows it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pgs_iterations: Option<usize>,
    /// Hold after the plan ends, s (default 1).
    pub hold_s: f64,
    /// Gravity in the base frame, m/s^2 (default -9.81 along x: supine).
    pub gravity_m_per_s2: [f64; 3],
}

impl SimulationSection {
    /// Solver substeps per step: as given, else the arms' default (with the pins compliant or
    /// not).
    pub fn substeps(&self, compliant_pins: bool) -> usize {
        self.substeps
            .unwrap_or_else(|| self.arms.substeps(compliant_pins))
    }

    /// Substeps of a step in a transient: as given, else the arms' default (the twin takes
    /// `substeps` when it is fewer).
    pub fn transient_substeps(&self, compliant_pins: bool) -> usize {
        self.transient_substeps
            .unwrap_or_else(|| self.arms.transient_substeps(compliant_pins))
    }

    /// Gauss-Seidel passes per substep: as given, else the arms' default.
    pub fn pgs_iterations(&self) -> usize {
        self.pgs_iterations
            .unwrap_or_else(|| self.arms.pgs_iterations())
    }
}

impl Default for SimulationSection {
    fn default() -> Self {
        Self {
            arms: crate::twin::model::ArmFormulation::default(),
            step_ms: 2.0,
            substeps: None,
            transient_substeps: None,
            pgs_iterations: None,
            hold_s: 1.0,
            gravity_m_per_s2: [-9.81, 0.0, 0.0],
        }
    }
}

/// `[tolerance]`: the final alignment a run must reach (exit code 1 beyond).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ToleranceSection {
    /// mm (default 1).
    pub translation_mm: f64,
    /// deg (default 1).
    pub angulation_deg: f64,
    /// deg (default 2).
    pub rotation_deg: f64,
    /// mm (default 1).
    pub length_mm: f64,
}

impl Default for ToleranceSection {
    fn default() -> Self {
        Self {
            translation_mm: 1.0,
            angulation_deg: 1.0,
            rotation_deg: 2.0,
            length_mm: 1.0,
        }
    }
}

/// `[outputs]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct OutputsSection {
    /// Folder for the report and recording (default "out").
    pub dir: String,
}

impl Default for OutputsSection {
    fn default() -> Self {
        Self { dir: "out".into() }
    }
}

/// `[fracture]`: the displacement of the distal fragment, in the proximal fragment's frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FractureSection {
    /// Shortening (overlap) along the axis, mm (default 20).
    pub overlap_mm: f64,
    /// Translation across the axis, x (anterior) and y, mm (default 10, 28).
    pub translation_mm: [f64; 2],
    /// Angulation about x then y, deg (default 6, -4).
    pub angulation_deg: [f64; 2],
    /// Axial rotation, deg (default 12).
    pub rotation_deg: f64,
    /// Fracture level as a fraction of the hip-to-knee distance (default 0.57, mid-shaft).
    pub level: f64,
    /// Fracture-plane obliquity, deg (default 0, transverse).
    pub obliquity_deg: f64,
}

impl Default for FractureSection {
    fn default() -> Self {
        let f = Fracture::default();
        Self {
            overlap_mm: f.overlap_m * 1e3,
            translation_mm: [f.translation_m[0] * 1e3, f.translation_m[1] * 1e3],
            angulation_deg: [
                f.angulation_rad[0].to_degrees(),
                f.angulation_rad[1].to_degrees(),
            ],
            rotation_deg: f.rotation_rad.to_degrees(),
            level: f.level,
            obliquity_deg: f.obliquity_rad.to_degrees(),
        }
    }
}

/// `[muscles]`: group scales of the gait2392 muscle model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct MusclesSection {
    /// Sum of all stiffnesses, N/mm (default 8).
    pub total_stiffness_n_per_mm: f64,
    /// Sum of all pretensions at rest length, N (default 420).
    pub total_pretension_n: f64,
    /// Sum of all damping coefficients, N s/mm (default 0.2).
    pub total_damping_n_s_per_mm: f64,
    /// Multiplies every stiffness and pretension (muscle tone; default 1).
    pub tone_scale: f64,
}

impl Default for MusclesSection {
    fn default() -> Self {
        let m = MuscleSpec::default();
        Self {
            total_stiffness_n_per_mm: m.total_stiffness_n_per_m * 1e-3,
            total_pretension_n: m.total_pretension_n,
            total_damping_n_s_per_mm: m.total_damping_n_s_per_m * 1e-3,
            tone_scale: 1.0,
        }
    }
}

/// `[carm]`: the C-arm geometry and the two views.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct CarmSection {
    /// `"perspective"` (default) or `"parallel"`.
    pub projection: ProjectionChoice,
    /// Source to detector, mm (default 1000).
    pub source_to_detector_mm: f64,
    /// Source to isocentre, mm (default 650).
    pub source_to_isocenter_mm: f64,
    /// Detector pixel pitch, mm (default 0.3).
    pub pixel_pitch_mm: f64,
    /// Detector size, pixels (default 1024 x 1024).
    pub size_px: [u32; 2],
    /// Circular field at the detector, mm (default 300).
    pub field_of_view_diameter_mm: f64,
    /// The two view angles about the C-arm axis, deg (default -45, 45).
    pub view_angles_deg: [f64; 2],
    /// Photons per pixel of the open beam (default 100000; 0 = no noise).
    pub photons_per_pixel: f64,
    /// Detector blur, sigma in pixels (default 0.7).
    pub blur_px: f64,
    /// Scatter-to-primary ratio of the scatter background (default 0: none). The scatter is
    /// this share of the primary image blurred by a broad Gaussian, added before the noise.
    pub scatter_to_primary: f64,
    /// Width of the scatter kernel, Gaussian sigma at the detector, mm (default 40).
    pub scatter_sigma_mm: f64,
    /// `"monochromatic"` (default, 60 keV) or `"tube"` (a polychromatic beam).
    pub spectrum: SpectrumChoice,
    /// The tube's peak voltage, kV (default 80; used when `spectrum = "tube"`).
    pub tube_voltage_kvp: f64,
    /// The tube's total filtration, mm of aluminium (default 2.5; used when
    /// `spectrum = "tube"`).
    pub filtration_mm_al: f64,
    /// Image-intensifier pincushion: the extra magnification at the field's edge, % (default 0:
    /// a flat-panel detector, no distortion).
    pub pincushion_percent: f64,
    /// Image-intensifier S-distortion: the image's turn at the field's edge, deg
    /// (counter-clockwise as seen; default 0).
    pub s_distortion_deg: f64,
    /// The distortion's centre from the principal point, mm at the detector along `(u, v)`
    /// (default 0, 0).
    pub distortion_centre_offset_mm: [f64; 2],
    /// `"grid"` (default): with a distorting intensifier, a calibration-grid shot is taken and
    /// both views are corrected with the distortion fitted to it before detection;
    /// `"uncorrected"`: the views go to detection as the intensifier gave them.
    pub distortion_correction: DistortionCorrection,
    /// The calibration grid's lattice pitch on the input face, mm (default 10).
    pub grid_pitch_mm: f64,
    /// The calibration grid's steel beads, diameter, mm (default 2).
    pub grid_bead_diameter_mm: f64,
    /// `"reported"` (default): each view carries the C-arm's reading of its angle; `"none"`:
    /// the coin alone gives it.
    pub angle_readout: AngleReadout,
    /// Standard uncertainty of the C-arm's angle readout, deg (default 1: a mobile C-arm's).
    pub reported_angle_sigma_deg: f64,
    /// Noise seed (default 1).
    pub seed: u64,
}

impl Default for CarmSection {
    fn default() -> Self {
        Self {
            projection: ProjectionChoice::default(),
            source_to_detector_mm: 1000.0,
            source_to_isocenter_mm: 650.0,
            pixel_pitch_mm: 0.3,
            size_px: [1024, 1024],
            field_of_view_diameter_mm: 300.0,
            view_angles_deg: [-45.0, 45.0],
            photons_per_pixel: 1.0e5,
            blur_px: 0.7,
            scatter_to_primary: 0.0,
            scatter_sigma_mm: 40.0,
            spectrum: SpectrumChoice::default(),
            tube_voltage_kvp: 80.0,
            filtration_mm_al: 2.5,
            pincushion_percent: 0.0,
            s_distortion_deg: 0.0,
            distortion_centre_offset_mm: [0.0, 0.0],
            distortion_correction: DistortionCorrection::default(),
            grid_pitch_mm: 10.0,
            grid_bead_diameter_mm: 2.0,
            angle_readout: AngleReadout::default(),
            reported_angle_sigma_deg: 1.0,
            seed: 1,
        }
    }
}

/// `[marker]`: the coin and where it is mounted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct MarkerSection {
    /// Coin diameter, mm (default 24.26).
    pub diameter_mm: f64,
    /// Coin thickness, mm (default 1.75).
    pub thickness_mm: f64,
    /// The coin's centre relative to the fracture, in the base frame, mm (default 0, 55, -50:
    /// 55 mm lateral, 50 mm proximal, clear of both fragments).
    pub offset_from_fracture_mm: [f64; 3],
    /// The coin's tilt about the marker's X axis (across the femur, perpendicular to the AP
    /// direction), deg (default 0: face-on in the AP view). A coin mounted obliquely is seen
    /// obliquely in every view, and its outline's orientation gives the view angle's sign.
    pub coin_tilt_deg: f64,
}

impl Default for MarkerSection {
    fn default() -> Self {
        Self {
            diameter_mm: 24.26,
            thickness_mm: 1.75,
            offset_from_fracture_mm: [0.0, 55.0, -50.0],
            coin_tilt_deg: 0.0,
        }
    }
}

impl Scenario {
    /// The anatomy the scenario describes, with the femur's `shape` as loaded (the root crate
    /// reads `femur.mesh`).
    pub fn anatomy_spec(&self, shape: crate::anatomy::femur::FemurShape) -> AnatomySpec {
        let f = &self.fracture;
        let m = &self.muscles;
        AnatomySpec {
            femur: FemurGeometry {
                length_m: self.femur.length_mm * 1e-3,
                outer_radius_m: 0.5e-3 * self.femur.shaft_diameter_mm,
                canal_radius_m: 0.5e-3 * self.femur.canal_diameter_mm,
                axis_fit_length_m: 1e-3 * self.femur.axis_fit_length_mm,
            },
            shape,
            fracture: Fracture {
                overlap_m: f.overlap_mm * 1e-3,
                translation_m: [f.translation_mm[0] * 1e-3, f.translation_mm[1] * 1e-3],
                angulation_rad: [
                    f.angulation_deg[0].to_radians(),
                    f.angulation_deg[1].to_radians(),
                ],
                rotation_rad: f.rotation_deg.to_radians(),
                level: f.level,
                obliquity_rad: f.obliquity_deg.to_radians(),
            },
            muscles: MuscleSpec {
                total_stiffness_n_per_m: m.total_stiffness_n_per_mm * 1e3,
                total_pretension_n: m.total_pretension_n,
                total_damping_n_s_per_m: m.total_damping_n_s_per_mm * 1e3,
                stiffness_scale: m.tone_scale,
                pretension_scale: m.tone_scale,
                ..MuscleSpec::default()
            },
            gravity_in_base: Vector3::from(self.simulation.gravity_m_per_s2),
            distal_pins: self
                .pins
                .distal_positions_mm
                .iter()
                .map(|d| crate::anatomy::model::PinSpec {
                    distance_from_fracture_m: d * 1e-3,
                    stiffness_n_per_m: self.pins.stiffness_n_per_mm * 1e3,
                })
                .collect(),
            ..AnatomySpec::default()
        }
    }

    /// The marker frame in the base frame. Marker Y is the C-arm axis, parallel to the femur
    /// and pointing proximally (so that the hip is at the top of the images); marker Z is the
    /// view direction at angle 0, base +x (anterior-posterior); marker X completes the frame.
    pub fn base_from_marker(&self, base_from_proximal: &Isometry3<f64>) -> Isometry3<f64> {
        let x = -Vector3::y();
        let y = -Vector3::z();
        let z = Vector3::x();
        let rotation = UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, y, z]));
        let offset = Vector3::from(self.marker.offset_from_fracture_mm) * 1e-3;
        Isometry3::from_parts(
            Translation3::from(base_from_proximal.translation.vector + offset),
            rotation,
        )
    }
}
