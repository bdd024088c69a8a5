//! Thigh muscles that span the fracture: lines of action from the OpenSim gait2392 model, at
//! their anatomical sites on the femur mesh (or mapped onto the straight parametric femur), with a pull-only linear spring-damper law capped at each
//! muscle's maximum isometric force.
//!
//! Source data: `sim/data/gait2392_thigh_muscles.csv`, from the OpenSim gait2392 model
//! (CC BY 3.0; Delp et al., IEEE Trans. Biomed. Eng. 37:757-767, 1990; see `sim/data/README.md`).

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::anatomy::femur::FemurModel;
use crate::error::AnatomyError;

/// The gait2392 thigh-muscle table, compiled into the library.
pub const GAIT2392_MUSCLES_CSV: &str = include_str!("../../data/gait2392_thigh_muscles.csv");

/// Hip-centre to knee distance of the gait2392 femur at knee angle 0, m (README of the data).
pub const GAIT2392_HIP_TO_KNEE_M: f64 = 0.3958207;
/// Pelvis points `p` are `p - PELVIS_HIP_CENTRE` in the femur_r frame, m.
const PELVIS_HIP_CENTRE: [f64; 3] = [-0.0707, -0.0661, 0.0835];
/// Tibia points `p` are `p + TIBIA_ORIGIN_IN_FEMUR` in the femur_r frame at knee angle 0, m.
const TIBIA_ORIGIN_IN_FEMUR: [f64; 3] = [-0.0044999, -0.3958207, 0.0];
/// Shaft cross-section centres (y, x, z) measured from the femur mesh (data README), m. The
/// twin's straight shaft is the least-squares line through them.
const SHAFT_CENTRES: [[f64; 3]; 3] = [
    [-0.10, 0.000, 0.036],
    [-0.22, 0.020, 0.025],
    [-0.32, 0.022, 0.013],
];
/// Conditional path points and the knee-angle range (rad) in which they are active
/// (muscle, 1-based point index, lower, upper), from the data README (-0.785398 there is -pi/4).
const CONDITIONAL_RANGES: [(&str, usize, f64, f64); 11] = [
    ("rect_fem_r", 2, -2.61799, -1.45997),
    ("vas_med_r", 3, -2.61799, -1.21004),
    ("vas_med_r", 4, -2.61799, -1.78006),
    ("vas_int_r", 3, -2.61799, -1.42),
    ("vas_lat_r", 3, -2.61799, -1.21004),
    ("vas_lat_r", 4, -2.61799, -1.92004),
    ("semimem_r", 2, -0.558505, 0.174533),
    ("semiten_r", 2, -0.331613, 0.174533),
    ("grac_r", 2, -0.436332, 0.174533),
    ("med_gas_r", 2, -std::f64::consts::FRAC_PI_4, 0.174533),
    ("lat_gas_r", 2, -std::f64::consts::FRAC_PI_4, 0.174533),
];
/// Half-width of the band around the fracture level within which a femoral attachment counts as
/// "at the fracture" rather than on one side (the data README's 50 mm mid-shaft band), m in the
/// gait2392 femur.
const BAND_HALF_WIDTH_M: f64 = 0.025;

/// Group parameters of the muscle model, and per-muscle overrides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MuscleSpec {
    /// Sum of all spanning muscles' stiffness, N/m, shared in proportion to maximum force.
    pub total_stiffness_n_per_m: f64,
    /// Sum of all pretensions at rest length, N, shared likewise.
    pub total_pretension_n: f64,
    /// Sum of all damping coefficients, N·s/m, shared likewise.
    pub total_damping_n_s_per_m: f64,
    /// Multiplies every stiffness (muscle tone).
    pub stiffness_scale: f64,
    /// Multiplies every pretension.
    pub pretension_scale: f64,
    /// Multiplies every damping coefficient.
    pub damping_scale: f64,
    /// Knee angle, rad (gait2392 convention: negative in flexion); selects conditional points.
    pub knee_angle_rad: f64,
    /// Per-muscle overrides, applied after the scales.
    pub overrides: Vec<MuscleOverride>,
}

impl Default for MuscleSpec {
    /// About 300 N in total at the start of the default fracture (20 mm overlap) and about
    /// 500 N at full distraction (10 mm past anatomical length).
    fn default() -> Self {
        Self {
            total_stiffness_n_per_m: 8000.0,
            total_pretension_n: 420.0,
            total_damping_n_s_per_m: 200.0,
            stiffness_scale: 1.0,
            pretension_scale: 1.0,
            damping_scale: 1.0,
            knee_angle_rad: 0.0,
            overrides: Vec::new(),
        }
    }
}

/// Replacement parameters for one muscle (each `None` keeps the group value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MuscleOverride {
    /// gait2392 muscle name, e.g. `rect_fem_r`.
    pub name: String,
    /// Stiffness, N/m.
    pub stiffness_n_per_m: Option<f64>,
    /// Pretension at rest length, N.
    pub pretension_n: Option<f64>,
    /// Damping, N·s/m.
    pub damping_n_s_per_m: Option<f64>,
    /// Pull-only ceiling, N.
    pub max_force_n: Option<f64>,
}

/// One muscle's line of action across the fracture, compiled.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Muscle {
    /// gait2392 name.
    pub name: String,
    /// Ceiling of the tension (the maximum isometric force), N.
    pub max_force_n: f64,
    /// The proximal end of the spanning segment, in the proximal fragment's frame, m.
    pub p_origin_in_proximal: Point3<f64>,
    /// The distal end of the spanning segment, in the distal fragment's frame, m.
    pub p_insertion_in_distal: Point3<f64>,
    /// Segment length in anatomical alignment (the rest length), m.
    pub rest_length_m: f64,
    /// N/m.
    pub stiffness_n_per_m: f64,
    /// Tension at rest length, N.
    pub pretension_n: f64,
    /// N·s/m.
    pub damping_n_s_per_m: f64,
}

impl Muscle {
    /// `max(0, pretension + k (L - L_rest) + c dL/dt)`, capped at the maximum force, N.
    pub fn tension(&self, length_m: f64, rate_m_per_s: f64) -> f64 {
        self.tension_with_tone(length_m, rate_m_per_s, 1.0)
    }

    /// [`Muscle::tension`] with the law times `tone` before the cap, N.
    pub fn tension_with_tone(&self, length_m: f64, rate_m_per_s: f64, tone: f64) -> f64 {
        let raw = self.pretension_n
            + self.stiffness_n_per_m * (length_m - self.rest_length_m)
            + self.damping_n_s_per_m * rate_m_per_s;
        (tone * raw).clamp(0.0, self.max_force_n)
    }
}

/// The spanning muscles of one anatomy (immutable, shared).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MuscleSet {
    /// In table order.
    pub muscles: Vec<Muscle>,
}

/// Muscle lengths, tensions and the pull on the distal fragment at one instant (per-step state;
/// reuse it across steps to avoid allocation).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MuscleState {
    /// Per muscle, m.
    pub lengths_m: Vec<f64>,
    /// Per muscle, m/s.
    pub rates_m_per_s: Vec<f64>,
    /// Per muscle, N.
    pub tensions_n: Vec<f64>,
    /// Total force the muscles exert on the distal fragment, proximal frame, N.
    pub force_on_distal_n: Vector3<f64>,
    /// Their moment about the distal fragment's origin, proximal frame, N·m.
    pub moment_on_distal_nm: Vector3<f64>,
}

impl MuscleState {
    /// Sum of all tensions, N.
    pub fn total_tension_n(&self) -> f64 {
        self.tensions_n.iter().sum()
    }
}

struct RawMuscle {
    name: String,
    max_force_n: f64,
    /// Active path points in the gait2392 femur frame.
    points: Vec<Point3<f64>>,
    /// For each point: `f64::INFINITY` on the pelvis, `-INFINITY` on the shank, else femur y.
    levels: Vec<f64>,
}

fn parse_table(csv: &str, knee_angle_rad: f64) -> Result<Vec<RawMuscle>, AnatomyError> {
    let mut out = Vec::new();
    for (index, line) in csv.lines().enumerate().skip(1) {
        let line_no = index + 1;
        let err = |problem: String| AnatomyError::MuscleTable {
            line: line_no,
            problem,
        };
        if line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.split(',').collect();
        let [name, force, _, _, _, _, points] = cols.as_slice() else {
            return Err(err(format!("expected 7 columns, found {}", cols.len())));
        };
        let max_force_n: f64 = force
            .parse()
            .map_err(|_| err(format!("max_isometric_force_n \"{force}\" is not a number")))?;
        let mut raw = RawMuscle {
            name: (*name).to_string(),
            max_force_n,
            points: Vec::new(),
            levels: Vec::new(),
        };
        for (k, point) in points.split(';').enumerate() {
            let fields: Vec<&str> = point.split(':').collect();
            if fields.len() < 4 {
                return Err(err(format!("path point \"{point}\" is not body:x:y:z")));
            }
            let mut xyz = [0.0; 3];
            for (slot, text) in xyz.iter_mut().zip(&fields[1..4]) {
                *slot = text
                    .parse()
                    .map_err(|_| err(format!("coordinate \"{text}\" is not a number")))?;
            }
            if fields.get(4) == Some(&"conditional") {
                let active = CONDITIONAL_RANGES
                    .iter()
                    .find(|(m, i, _, _)| *m == *name && *i == k + 1)
                    .is_some_and(|(_, _, lo, hi)| (*lo..=*hi).contains(&knee_angle_rad));
                if !active {
                    continue;
                }
            }
            let (p, level) = match fields[0] {
                "pelvis" => (
                    Vector3::from(xyz) - Vector3::from(PELVIS_HIP_CENTRE),
                    f64::INFINITY,
                ),
                "femur_r" => (Vector3::from(xyz), xyz[1]),
                "tibia_r" => (
                    Vector3::from(xyz) + Vector3::from(TIBIA_ORIGIN_IN_FEMUR),
                    f64::NEG_INFINITY,
                ),
                // Foot points (the gastrocnemii) never span a femoral-shaft fracture.
                _ => (Vector3::from(xyz), f64::NEG_INFINITY),
            };
            raw.points.push(Point3::from(p));
            raw.levels.push(level);
        }
        out.push(raw);
    }
    Ok(out)
}

/// Least-squares line `(x, z) = a + b y` through the measured shaft centres.
fn shaft_axis() -> ([f64; 2], [f64; 2]) {
    let n = SHAFT_CENTRES.len() as f64;
    let mean = |k: usize| SHAFT_CENTRES.iter().map(|c| c[k]).sum::<f64>() / n;
    let (my, mx, mz) = (mean(0), mean(1), mean(2));
    let syy: f64 = SHAFT_CENTRES.iter().map(|c| (c[0] - my).powi(2)).sum();
    let slope = |k: usize, m: f64| {
        SHAFT_CENTRES
            .iter()
            .map(|c| (c[0] - my) * (c[k] - m))
            .sum::<f64>()
            / syy
    };
    let (bx, bz) = (slope(1, mx), slope(2, mz));
    ([mx - bx * my, mz - bz * my], [bx, bz])
}

impl MuscleSet {
    /// The muscles that span a fracture at `level` (fraction of the hip-to-knee distance from
    /// the hip) of a femur `femur_length_m` long, with the spring law of `spec`.
    ///
    /// Mapping: gait2392 points keep their offset from the measured shaft line (so the bowed,
    /// 9-degree-inclined shaft becomes the twin's straight one), are scaled by
    /// `femur_length_m / 0.3958 m`, and are placed in the fragment frames: x anterior, y lateral,
    /// z distal, origin at the fracture on the axis. A muscle spans the fracture when it has an
    /// active point above and one below the 50 mm band around the level; its line of action is
    /// the path segment that crosses the level, and only that segment's length changes as the
    /// fragments move.
    pub fn gait2392(
        level: f64,
        femur_length_m: f64,
        spec: &MuscleSpec,
    ) -> Result<Self, AnatomyError> {
        let range = AnatomyError::check;
        range(
            "fracture level",
            level,
            (0.2..=0.8).contains(&level),
            "0.2 to 0.8 of the hip-to-knee distance (the shaft)",
        )?;
        range(
            "femur length",
            femur_length_m,
            (0.3..=0.6).contains(&femur_length_m),
            "0.3 to 0.6 m",
        )?;
        let y_fracture = -level * GAIT2392_HIP_TO_KNEE_M;
        let scale = femur_length_m / GAIT2392_HIP_TO_KNEE_M;
        let (axis_at_zero, axis_slope) = shaft_axis();
        let to_proximal = |p: &Point3<f64>| {
            let ax = axis_at_zero[0] + axis_slope[0] * p.y;
            let az = axis_at_zero[1] + axis_slope[1] * p.y;
            Point3::new(
                (p.x - ax) * scale,
                (p.z - az) * scale,
                -(p.y - y_fracture) * scale,
            )
        };
        // In alignment the distal frame coincides with the proximal one.
        Self::from_table(y_fracture, &to_proximal, &Isometry3::identity(), spec)
    }

    /// The muscles that span the fracture of a femur model built from the gait2392 mesh (or a
    /// mesh in its frame): each attachment is the anatomical site of the OpenSim data in the
    /// femur's own frame, scaled with the mesh, and carried into the fragment frames of the
    /// intact bone.
    pub fn gait2392_on(femur: &FemurModel, spec: &MuscleSpec) -> Result<Self, AnatomyError> {
        let femur_from_proximal = femur.femur_from_proximal;
        let y_fracture = femur_from_proximal.translation.vector.y / femur.scale;
        let proximal_from_femur = femur_from_proximal.inverse();
        let scale = femur.scale;
        let to_proximal = |p: &Point3<f64>| proximal_from_femur * (p * scale);
        Self::from_table(
            y_fracture,
            &to_proximal,
            &femur.proximal_from_distal_intact.inverse(),
            spec,
        )
    }

    /// The spanning muscles of the gait2392 table for a fracture at height `y_fracture` of the
    /// femur_r frame (m, unscaled), with `to_proximal` mapping femur_r points into the proximal
    /// fragment's frame and `distal_from_proximal` the intact relation of the fragment frames.
    fn from_table(
        y_fracture: f64,
        to_proximal: &dyn Fn(&Point3<f64>) -> Point3<f64>,
        distal_from_proximal: &Isometry3<f64>,
        spec: &MuscleSpec,
    ) -> Result<Self, AnatomyError> {
        let range = AnatomyError::check;
        for (field, value) in [
            ("total muscle stiffness", spec.total_stiffness_n_per_m),
            ("total muscle pretension", spec.total_pretension_n),
            ("total muscle damping", spec.total_damping_n_s_per_m),
            ("muscle stiffness scale", spec.stiffness_scale),
            ("muscle pretension scale", spec.pretension_scale),
            ("muscle damping scale", spec.damping_scale),
        ] {
            range(
                field,
                value,
                value.is_finite() && value >= 0.0,
                "a finite number >= 0",
            )?;
        }
        let raw = parse_table(GAIT2392_MUSCLES_CSV, spec.knee_angle_rad)?;
        let mut spanning = Vec::new();
        for muscle in &raw {
            let above = muscle
                .levels
                .iter()
                .any(|&y| y > y_fracture + BAND_HALF_WIDTH_M);
            let below = muscle
                .levels
                .iter()
                .any(|&y| y < y_fracture - BAND_HALF_WIDTH_M);
            if !(above && below) {
                continue;
            }
            let crossing = muscle
                .levels
                .windows(2)
                .position(|w| w[0] > y_fracture && w[1] <= y_fracture);
            let Some(k) = crossing else { continue };
            let origin = to_proximal(&muscle.points[k]);
            let insertion = distal_from_proximal * to_proximal(&muscle.points[k + 1]);
            spanning.push((muscle, origin, insertion));
        }
        let total_force: f64 = spanning.iter().map(|(m, _, _)| m.max_force_n).sum();
        let mut muscles: Vec<Muscle> = spanning
            .into_iter()
            .map(|(m, origin, insertion)| {
                let share = m.max_force_n / total_force;
                Muscle {
                    name: m.name.clone(),
                    max_force_n: m.max_force_n,
                    p_origin_in_proximal: origin,
                    p_insertion_in_distal: insertion,
                    rest_length_m: (distal_from_proximal.inverse() * insertion - origin).norm(),
                    stiffness_n_per_m: spec.total_stiffness_n_per_m * spec.stiffness_scale * share,
                    pretension_n: spec.total_pretension_n * spec.pretension_scale * share,
                    damping_n_s_per_m: spec.total_damping_n_s_per_m * spec.damping_scale * share,
                }
            })
            .collect();
        for o in &spec.overrides {
            let known = muscles
                .iter()
                .map(|m| m.name.as_str())
                .collect::<Vec<_>>()
                .join(", ");
            let Some(m) = muscles.iter_mut().find(|m| m.name == o.name) else {
                return Err(AnatomyError::UnknownMuscle {
                    name: o.name.clone(),
                    known,
                });
            };
            for (field, value) in [
                ("stiffness_n_per_m", o.stiffness_n_per_m),
                ("pretension_n", o.pretension_n),
                ("damping_n_s_per_m", o.damping_n_s_per_m),
                ("max_force_n", o.max_force_n),
            ] {
                if let Some(v) = value {
                    range(
                        &format!("muscle {} {field}", o.name),
                        v,
                        v.is_finite() && v >= 0.0,
                        "a finite number >= 0",
                    )?;
                }
            }
            m.stiffness_n_per_m = o.stiffness_n_per_m.unwrap_or(m.stiffness_n_per_m);
            m.pretension_n = o.pretension_n.unwrap_or(m.pretension_n);
            m.damping_n_s_per_m = o.damping_n_s_per_m.unwrap_or(m.damping_n_s_per_m);
            m.max_force_n = o.max_force_n.unwrap_or(m.max_force_n);
        }
        Ok(Self { muscles })
    }

    /// Lengths, rates, tensions and the total pull on the distal fragment, for the distal
    /// fragment at `proximal_from_distal` moving with `twist` (velocity of the distal origin and
    /// angular velocity, both in the proximal frame, m/s and rad/s; `None` for rest).
    pub fn evaluate(
        &self,
        proximal_from_distal: &Isometry3<f64>,
        twist: Option<(Vector3<f64>, Vector3<f64>)>,
        state: &mut MuscleState,
    ) {
        self.evaluate_with_tone(proximal_from_distal, twist, 1.0, state);
    }

    /// [`MuscleSet::evaluate`] with every muscle's tension law times `tone` (a spasm), each
    /// still capped at its maximum force.
    pub fn evaluate_with_tone(
        &self,
        proximal_from_distal: &Isometry3<f64>,
        twist: Option<(Vector3<f64>, Vector3<f64>)>,
        tone: f64,
        state: &mut MuscleState,
    ) {
        let n = self.muscles.len();
        state.lengths_m.resize(n, 0.0);
        state.rates_m_per_s.resize(n, 0.0);
        state.tensions_n.resize(n, 0.0);
        state.force_on_distal_n = Vector3::zeros();
        state.moment_on_distal_nm = Vector3::zeros();
        let origin_of_distal = proximal_from_distal.translation.vector;
        for (i, m) in self.muscles.iter().enumerate() {
            let insertion = proximal_from_distal * m.p_insertion_in_distal;
            let span = m.p_origin_in_proximal - insertion;
            let length = span.norm();
            let unit = if length > 0.0 {
                span / length
            } else {
                Vector3::zeros()
            };
            let rate = match twist {
                Some((v, w)) => {
                    let v_insertion = v + w.cross(&(insertion.coords - origin_of_distal));
                    -unit.dot(&v_insertion)
                }
                None => 0.0,
            };
            let tension = m.tension_with_tone(length, rate, tone);
            let force = unit * tension;
            state.lengths_m[i] = length;
            state.rates_m_per_s[i] = rate;
            state.tensions_n[i] = tension;
            state.force_on_distal_n += force;
            state.moment_on_distal_nm += (insertion.coords - origin_of_distal).cross(&force);
        }
    }
}
