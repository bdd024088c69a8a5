//! The rerun sink: a `.rrd` recording of a run on a `sim_time` timeline. A 3D scene in the base
//! frame (rings, arms, both fragments, muscles coloured by tension, both C-arm views as cameras
//! with their X-rays), the two X-rays with what was detected drawn on them, and time series of
//! every actuator effort, joint reaction, muscle tension, alignment error and closure gap, with
//! the plan's steps as a text log. Only this crate links rerun (DESIGN §3).

use std::path::Path;

use crate::error::{Error, ErrorKind, Result, ResultExt};
use imaging::TriangleMesh;
use nalgebra::{Isometry3, Point3, Vector3};
use rerun::{
    Arrows3D, ColorModel, Image, LineStrips3D, Mesh3D, Pinhole, RecordingStream,
    RecordingStreamBuilder, Scalars, SeriesLines, TextLog, Transform3D,
};
use sim::{Plan, TwinState};

use crate::pipeline::{Acquired, Estimated, Prepared};

/// The timeline of the twin's simulated time.
pub const TIMELINE: &str = "sim_time";

fn p3(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

fn v3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// A rigid transform for rerun.
fn transform(pose: &Isometry3<f64>) -> Transform3D {
    let q = pose.rotation.coords;
    Transform3D::from_translation_rotation(
        v3(&pose.translation.vector),
        rerun::Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
    )
}

/// A closed mesh as a rerun mesh with smooth vertex normals and one colour.
fn mesh3d(mesh: &TriangleMesh, rgba: [u8; 4]) -> Mesh3D {
    let mut normals = vec![Vector3::zeros(); mesh.vertices.len()];
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i]);
        let n = (b - a).cross(&(c - a));
        for i in t {
            normals[*i] += n;
        }
    }
    Mesh3D::new(mesh.vertices.iter().map(p3))
        .with_triangle_indices(mesh.triangles.iter().map(|t| t.map(|i| i as u32)))
        .with_vertex_normals(
            normals
                .iter()
                .map(|n| v3(&n.try_normalize(1e-18).unwrap_or_else(Vector3::z))),
        )
        .with_albedo_factor(rgba)
}

/// A link's URDF visuals as one mesh in the link's frame, with per-vertex colours.
fn link_mesh(visuals: &[robot_model::Visual]) -> Option<Mesh3D> {
    let mut all = TriangleMesh {
        vertices: Vec::new(),
        triangles: Vec::new(),
    };
    let mut colours = Vec::new();
    for v in visuals {
        let shape = match v.shape {
            robot_model::VisualShape::Box(size) => TriangleMesh::cuboid(size),
            robot_model::VisualShape::Cylinder { radius_m, length_m } => {
                TriangleMesh::cylinder(radius_m, -0.5 * length_m, 0.5 * length_m, 24, 2)
            }
            robot_model::VisualShape::Sphere(r) => TriangleMesh::cylinder(r, -r, r, 16, 2),
        }
        .transformed(&v.link_from_visual);
        let offset = all.vertices.len();
        let rgba = v.rgba.map(|c| (255.0 * c.clamp(0.0, 1.0)) as u8);
        colours.extend(std::iter::repeat_n(rgba, shape.vertices.len()));
        all.vertices.extend(shape.vertices);
        all.triangles
            .extend(shape.triangles.iter().map(|t| t.map(|i| i + offset)));
    }
    (!all.triangles.is_empty())
        .then(|| mesh3d(&all, [255, 255, 255, 255]).with_vertex_colors(colours))
}

/// Poses of every robot link with visuals at a moving-ring pose (`None`: out of reach), by
/// A fault's window and what it acts on, for drawing it in the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Faulted {
    /// Start, s.
    pub from_s: f64,
    /// End, s (infinite: to the end).
    pub to_s: f64,
    /// The faulted actuator.
    pub actuator: Option<robot_model::ActuatorId>,
    /// Every arm (a power loss).
    pub every_arm: bool,
    /// The distal pins (a loosening).
    pub pins: bool,
}

impl Faulted {
    /// The windows of the faults in a run's events.
    pub fn from_events(events: &[sim::TwinEvent]) -> Vec<Self> {
        let mut out: Vec<(Self, sim::FaultKindChoice, String)> = Vec::new();
        for e in events {
            if let sim::TwinEvent::Fault {
                time_s,
                kind,
                subject,
                actuator,
                started,
            } = e
            {
                if *started {
                    out.push((
                        Self {
                            from_s: *time_s,
                            to_s: f64::INFINITY,
                            actuator: *actuator,
                            every_arm: *kind == sim::FaultKindChoice::PowerLoss,
                            pins: *kind == sim::FaultKindChoice::PinLoosening,
                        },
                        *kind,
                        subject.clone(),
                    ));
                } else if let Some(open) = out
                    .iter_mut()
                    .rev()
                    .find(|(f, k, s)| k == kind && s == subject && f.to_s.is_infinite())
                {
                    open.0.to_s = *time_s;
                }
            }
        }
        out.into_iter().map(|(f, _, _)| f).collect()
    }
}

/// link name: the fixed ring, the moving ring, and each arm's cardan, cylinder and rod.
fn link_poses(
    robot: &robot_model::RobotModel,
    base_from_ring: &Isometry3<f64>,
) -> Option<Vec<(String, Isometry3<f64>)>> {
    let ik = robot.inverse_kinematics(base_from_ring).ok()?;
    let arms = robot.arm_link_poses(&ik.joints);
    let mut out = vec![
        (robot.fixed_ring_link.clone(), Isometry3::identity()),
        (robot.moving_ring_link.clone(), *base_from_ring),
    ];
    for (arm, poses) in robot.arms.iter().zip(arms) {
        for (name, pose) in arm.links.names.iter().zip(poses) {
            out.push((name.clone(), pose));
        }
    }
    Some(out)
}

/// Tension (N, up to the muscle's maximum) as a colour: blue (slack) to red (at its maximum).
fn tension_colour(t: f64, max: f64) -> [u8; 4] {
    let f = (t / max.max(1.0)).clamp(0.0, 1.0).sqrt();
    [
        (40.0 + 215.0 * f) as u8,
        (80.0 * (1.0 - f)) as u8,
        (255.0 * (1.0 - f)) as u8,
        255,
    ]
}

/// The half-pins of one fragment as segments in the base frame: from its axis at each position
/// (mm from the fracture, towards `side` = -1 proximal or +1 distal along the fragment's z) out
/// across the shaft in the scenario's pin direction, to the ring's radius.
fn pin_strips(
    prep: &Prepared,
    base_from_fragment: &Isometry3<f64>,
    positions_mm: &[f64],
    side: f64,
) -> Vec<[[f32; 3]; 2]> {
    let across = prep.scenario.pins.direction_in_fragment() * prep.robot.characteristic_length_m;
    positions_mm
        .iter()
        .map(|d| {
            let base = Point3::new(0.0, 0.0, side * 1e-3 * d);
            [
                p3(&(base_from_fragment * base)),
                p3(&(base_from_fragment * (base + across))),
            ]
        })
        .collect()
}

/// A failure to log is a failure of the recording's file or connection.
impl From<rerun::RecordingStreamError> for Error {
    fn from(e: rerun::RecordingStreamError) -> Self {
        Error::caused(ErrorKind::Environment, "cannot log to the recording", e)
    }
}

/// An open recording.
pub struct Recording {
    rec: RecordingStream,
}

impl Recording {
    /// Start a recording saved to `path`; `name` (the scenario) names the recording.
    pub fn save(path: &Path, name: &str) -> Result<Self> {
        let rec = RecordingStreamBuilder::new("robossis")
            .recording_name(name)
            .save(path)
            .environment(format!("cannot open the recording {}", path.display()))?;
        Ok(Self { rec })
    }

    /// Start a recording streamed to a running viewer or server at `url`
    /// (`rerun+http://HOST:PORT/proxy`).
    pub fn connect(url: &str, name: &str) -> Result<Self> {
        let rec = RecordingStreamBuilder::new("robossis")
            .recording_name(name)
            .connect_grpc_opts(url)
            .bad_input(format!(
                "--connect {url}: not a viewer URL (write it as rerun+http://HOST:PORT/proxy)"
            ))?;
        Ok(Self { rec })
    }

    /// Flush what was logged to a connection, waiting at most `timeout`.
    pub fn finish_within(self, timeout: std::time::Duration) -> Result<()> {
        self.rec
            .flush_with_timeout(timeout)
            .environment("the viewer did not take the recording")
    }

    /// The default layout: the 3D scene beside the two X-rays (and the calibration-grid shot
    /// when `grid`, the check shots' views when `checks`), with the plots below. The effort
    /// plots are scaled to the efforts in `states`: the monitor's limits are drawn but do not set
    /// the scale (at about 1,400 N they would flatten 200 N forces to lines).
    pub fn send_layout(
        &self,
        robot: &robot_model::RobotModel,
        (grid, checks): (bool, bool),
        states: &[sim::TwinState],
    ) -> Result<()> {
        use rerun::blueprint::{
            Blueprint, BlueprintActivation, ContainerLike, Horizontal, Spatial2DView,
            Spatial3DView, Tabs, TextLogView, TimeSeriesView, Vertical,
        };
        let series =
            |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin).into();
        // One view per kind of actuator (N and N m apart), each effort with the safety
        // monitor's limits.
        let mut ranges = Vec::new();
        let mut efforts = |kind: robot_model::ActuatorKind, name: &str| {
            let ids: Vec<_> = robot_model::ActuatorId::ALL
                .iter()
                .filter(|id| id.kind == kind)
                .collect();
            let values: Vec<f64> = states
                .iter()
                .flat_map(|s| ids.iter().map(|id| s.actuator_efforts[id.index()]))
                .collect();
            let contents: Vec<String> = ids
                .iter()
                .flat_map(|id| {
                    let joint = &robot.actuator(**id).name;
                    [
                        format!("+ /plots/actuators/{joint}"),
                        format!("+ /plots/actuators/limits/{joint}"),
                    ]
                })
                .collect();
            let view: ContainerLike = TimeSeriesView::new(name)
                .with_origin("plots/actuators")
                .with_contents(contents)
                .into();
            if let Some(path) = super::blueprint_axes::view_path(&view)
                && !values.is_empty()
            {
                ranges.push((path, super::html::plots::data_range([&values[..]])));
            }
            view
        };
        let (extend, swing) = (
            efforts(robot_model::ActuatorKind::Extend, "extend forces (N)"),
            efforts(robot_model::ActuatorKind::Swing, "swing torques (N m)"),
        );
        let layout = Vertical::new([
            Horizontal::new([
                Spatial3DView::new("robot, bones and muscles")
                    .with_origin("world")
                    .into(),
                Vertical::new(
                    [
                        Some(("view 1", "xray/view1")),
                        Some(("view 2", "xray/view2")),
                        grid.then_some(("calibration grid", "xray/grid")),
                        checks.then_some(("check view 1", "xray/check/view1")),
                        checks.then_some(("check view 2", "xray/check/view2")),
                    ]
                    .into_iter()
                    .flatten()
                    .map(|(name, origin)| Spatial2DView::new(name).with_origin(origin).into()),
                )
                .into(),
            ])
            .with_column_shares([2.0, 1.0])
            .into(),
            Horizontal::new([
                Tabs::new([
                    extend,
                    swing,
                    series("muscles", "plots/muscles"),
                    series("joint reactions", "plots/reactions"),
                    series("ball forces, base frame", "plots/reaction_components"),
                ])
                .into(),
                Tabs::new([
                    series("alignment error", "plots/alignment"),
                    series("closure gap", "plots/loop_residual_mm"),
                    TextLogView::new("faults and safety")
                        .with_origin("events")
                        .into(),
                    TextLogView::new("plan steps").with_origin("plan").into(),
                ])
                .into(),
            ])
            .into(),
        ])
        .with_row_shares([3.0, 2.0]);
        super::blueprint_axes::send(
            &self.rec,
            &Blueprint::new(layout),
            &ranges,
            BlueprintActivation {
                make_active: true,
                make_default: true,
            },
        )
    }

    /// What does not change: the fixed ring, the proximal fragment, the C-arm views and X-rays.
    pub fn log_static(
        &self,
        prep: &Prepared,
        acq: &Acquired,
        est: &Estimated,
        plan: &Plan,
    ) -> Result<()> {
        let r = &self.rec;
        for joint in prep.robot.actuators() {
            r.log_static(
                format!("plots/actuators/limits/{}", joint.name).as_str(),
                &SeriesLines::new()
                    .with_names([
                        format!("{} safety limit +", joint.name),
                        format!("{} safety limit -", joint.name),
                    ])
                    .with_colors([[200u8, 40, 40], [200, 40, 40]])
                    .with_widths([1.0f32]),
            )?;
        }
        for arm in &prep.robot.arms {
            r.log_static(
                format!("plots/reaction_components/{}_n", arm.ball.name).as_str(),
                &SeriesLines::new().with_names(["x", "y", "z"]),
            )?;
        }
        // The robot: each link's URDF visuals logged once in its own frame, moved by its
        // transform at every state.
        for (link, visuals) in &prep.robot.visuals {
            if let Some(mesh) = link_mesh(visuals) {
                r.log_static(format!("world/robot/{link}").as_str(), &mesh)?;
            }
        }
        if let Some(poses) = link_poses(&prep.robot, &prep.robot.base_from_ring_home) {
            for (link, pose) in poses {
                r.log(format!("world/robot/{link}").as_str(), &transform(&pose))?;
            }
        }
        // The bones: the same closed fragment meshes as the X-rays and the checks, the
        // proximal fixed, the distal moved by its transform.
        let a = &prep.anatomy;
        r.log_static(
            "world/bones/proximal",
            &mesh3d(&a.model.proximal.mesh, [235, 225, 200, 255]),
        )?;
        r.log_static("world/bones/proximal", &transform(&a.base_from_proximal))?;
        r.log_static(
            "world/bones/distal",
            &mesh3d(&a.model.distal.mesh, [235, 215, 180, 255]),
        )?;
        let pin_radius = (0.5e-3 * prep.scenario.pins.diameter_mm) as f32;
        for (side, positions, sign) in [
            ("proximal", &prep.scenario.pins.proximal_positions_mm, -1.0),
            ("distal", &prep.scenario.pins.distal_positions_mm, 1.0),
        ] {
            r.log_static(
                format!("world/bones/{side}/pins").as_str(),
                &LineStrips3D::new(pin_strips(prep, &Isometry3::identity(), positions, sign))
                    .with_radii([pin_radius])
                    .with_colors([[170, 180, 195, 255]]),
            )?;
        }
        for (k, ((image, geometry), detection)) in est
            .views
            .images
            .iter()
            .zip(&est.views.geometries)
            .zip(&est.detections)
            .enumerate()
        {
            // The camera at the true source (base frame), looking along w with u right, v down.
            let pose = &acq.true_poses[k];
            let to_base = prep.base_from_marker;
            let origin = to_base * pose.origin_in_marker;
            let (u, v, w) = (
                to_base.rotation * pose.u,
                to_base.rotation * pose.v,
                to_base.rotation * pose.w,
            );
            let entity = format!("world/carm/view{}", k + 1);
            // The camera frame must be a rotation: when (u, v, w) is left-handed, its y axis is
            // -v and the pinhole's y focal length is negative, which flips the image back.
            // The camera frame must be a rotation: (u, v, w) is left-handed, so the camera's x
            // axis is -u and the image is drawn mirrored left to right (with its principal point),
            // which puts every pixel back where its ray meets the detector.
            let mirrored = u.cross(&v).dot(&w) < 0.0;
            let x_axis = if mirrored { -u } else { u };
            r.log_static(
                entity.as_str(),
                &Transform3D::from_translation(p3(&origin)).with_mat3x3([
                    v3(&x_axis),
                    v3(&v),
                    v3(&w),
                ]),
            )?;
            let focal = (geometry.source_to_detector_mm / geometry.pixel_pitch_mm) as f32;
            let cx = if mirrored {
                f64::from(geometry.width_px) - geometry.principal_point_px[0]
            } else {
                geometry.principal_point_px[0]
            };
            r.log_static(
                entity.as_str(),
                &Pinhole::from_focal_length_and_resolution(
                    [focal, focal],
                    [geometry.width_px as f32, geometry.height_px as f32],
                )
                .with_principal_point([cx as f32, geometry.principal_point_px[1] as f32])
                .with_image_plane_distance(geometry.sid_m() as f32),
            )?;
            r.log_static(
                format!("{entity}/xray").as_str(),
                &Image::from_elements(
                    &imaging::detect::clinical_view(image, mirrored),
                    [image.width(), image.height()],
                    ColorModel::L,
                ),
            )?;
            let overlay = imaging::detect::overlay::overlay(image, detection);
            r.log_static(
                format!("xray/view{}", k + 1).as_str(),
                &Image::from_rgb24(overlay.into_raw(), [image.width(), image.height()]),
            )?;
        }
        if let Some(intensifier) = &acq.intensifier {
            let shot = &intensifier.grid_shot;
            // The calibration-grid shot as the intensifier gave it (the views above are shown
            // as detection saw them: corrected, unless the scenario leaves them uncorrected).
            r.log_static(
                "xray/grid",
                &Image::from_elements(
                    &imaging::detect::clinical_view(shot, false),
                    [shot.width(), shot.height()],
                    ColorModel::L,
                ),
            )?;
        }
        for step in &plan.steps {
            r.set_duration_secs(TIMELINE, step.start_s);
            r.log(
                "plan/step",
                &TextLog::new(format!(
                    "step {} ({:.1} to {:.1} s)",
                    step.kind.name(),
                    step.start_s,
                    step.end_s
                )),
            )?;
        }
        Ok(())
    }

    /// The run's faults, safety crossings, stops and resumes on the timeline, as a text log
    /// with a level (faults warn, safety stops are errors).
    pub fn log_events(&self, events: &[sim::TwinEvent]) -> Result<()> {
        let r = &self.rec;
        for event in events {
            r.set_duration_secs(TIMELINE, event.time_s());
            let level = match event.level() {
                sim::twin::EventLevel::Info => rerun::TextLogLevel::INFO,
                sim::twin::EventLevel::Warn => rerun::TextLogLevel::WARN,
                sim::twin::EventLevel::Error => rerun::TextLogLevel::ERROR,
            };
            r.log("events", &TextLog::new(event.message()).with_level(level))?;
        }
        Ok(())
    }

    /// The check shots on the timeline: each one's views (`xray/check/view1`, `view2`), its
    /// measured residual beside the twin's true one (`plots/alignment/check_*`), a line in the
    /// plan's log; and the corrections' states after the first run's end.
    pub fn log_check_shots(
        &self,
        prep: &Prepared,
        checked: &crate::pipeline::Checked,
    ) -> Result<()> {
        let r = &self.rec;
        for shot in &checked.shots {
            r.set_duration_secs(TIMELINE, shot.time_s);
            for (k, image) in shot.views.iter().enumerate() {
                r.log(
                    format!("xray/check/view{}", k + 1).as_str(),
                    &Image::from_elements(
                        &imaging::detect::clinical_view(image, false),
                        [image.width(), image.height()],
                        ColorModel::L,
                    ),
                )?;
            }
            if let Some(m) = &shot.measured {
                for (name, value) in [
                    ("translation_mm", m.translation_mm),
                    ("angulation_deg", m.angulation_deg),
                    ("rotation_deg", m.rotation_deg),
                    ("length_mm", m.length_mm),
                ] {
                    r.log(
                        format!("plots/alignment/check_{name}").as_str(),
                        &Scalars::single(value),
                    )?;
                }
            }
            let verdict = match (&shot.measured, shot.within_tolerance) {
                (None, _) => format!(
                    "not read: {}",
                    shot.problem.as_deref().unwrap_or("no reason given")
                ),
                (Some(_), true) => "within the tolerance: the reduction is confirmed".into(),
                (Some(_), false) => match &shot.correction {
                    Some(c) => format!(
                        "beyond the tolerance: a correction of {:.1} s",
                        c.duration_s
                    ),
                    None => "beyond the tolerance, no correction left".into(),
                },
            };
            r.log(
                "plan/check",
                &TextLog::new(format!("check shot {}: {verdict}", shot.shot)),
            )?;
        }
        for state in &checked.correction_states {
            self.log_state(prep, state)?;
        }
        Ok(())
    }

    /// The faulted parts at one recorded state, drawn in red over the scene: each faulted
    /// actuator's arm (every arm in a power loss), the loosening pins, or a clear when none.
    pub fn log_faulted(&self, prep: &Prepared, s: &TwinState, faulted: &[Faulted]) -> Result<()> {
        let r = &self.rec;
        let active: Vec<&Faulted> = faulted
            .iter()
            .filter(|f| (f.from_s..f.to_s).contains(&s.time_s))
            .collect();
        if active.is_empty() {
            r.log("world/faulted", &rerun::Clear::recursive())?;
            return Ok(());
        }
        let Ok(ik) = prep.robot.inverse_kinematics(&s.base_from_ring) else {
            return Ok(());
        };
        let mut strips = Vec::new();
        if active.iter().any(|f| f.pins) {
            // The loosening pins, in the fragment as it sits now, thicker than the pins.
            let radius = (1.0e-3 * prep.scenario.pins.diameter_mm) as f32;
            r.log(
                "world/faulted/pins",
                &LineStrips3D::new(pin_strips(
                    prep,
                    &s.base_from_distal,
                    &prep.scenario.pins.distal_positions_mm,
                    1.0,
                ))
                .with_radii([radius])
                .with_colors([[230u8, 30, 30, 255]]),
            )?;
        }
        for f in &active {
            let arms: Vec<usize> = match f.actuator {
                Some(id) => vec![id.arm],
                None if f.every_arm => (0..ik.arms.len()).collect(),
                None => Vec::new(),
            };
            for i in arms {
                let g = &ik.arms[i];
                strips.push([p3(&g.p_universal_in_base), p3(&g.p_ball_in_base)]);
            }
        }
        // Wider than the arm's own cylinder (about 30 mm), so that it shows around it.
        r.log(
            "world/faulted/arms",
            &LineStrips3D::new(strips)
                .with_radii([0.022f32])
                .with_colors([[230u8, 30, 30, 255]]),
        )?;
        Ok(())
    }

    /// One recorded twin state.
    pub fn log_state(&self, prep: &Prepared, s: &TwinState) -> Result<()> {
        let r = &self.rec;
        r.set_duration_secs(TIMELINE, s.time_s);
        let robot = &prep.robot;
        if let Some(poses) = link_poses(robot, &s.base_from_ring) {
            for (link, pose) in poses.iter().skip(1) {
                r.log(format!("world/robot/{link}").as_str(), &transform(pose))?;
            }
        }
        let a = &prep.anatomy;
        let d = s.base_from_distal;
        r.log("world/bones/distal", &transform(&d))?;
        let proximal = a.base_from_proximal;
        let lines: Vec<[[f32; 3]; 2]> = a
            .muscles
            .muscles
            .iter()
            .map(|m| {
                [
                    p3(&(proximal * m.p_origin_in_proximal)),
                    p3(&(d * m.p_insertion_in_distal)),
                ]
            })
            .collect();
        let colours: Vec<[u8; 4]> = a
            .muscles
            .muscles
            .iter()
            .zip(&s.muscle_tensions_n)
            .map(|(m, t)| tension_colour(*t, m.max_force_n))
            .collect();
        r.log(
            "world/muscles",
            &LineStrips3D::new(lines)
                .with_radii([0.003f32])
                .with_colors(colours),
        )?;
        let monitor = prep
            .scenario
            .safety
            .enabled
            .then_some(prep.scenario.safety.effort_fraction);
        for (k, joint) in robot.actuators().iter().enumerate() {
            r.log(
                format!("plots/actuators/{}", joint.name).as_str(),
                &Scalars::new([s.actuator_efforts[k]]),
            )?;
            // The safety monitor's effort limit, both signs, beside each effort.
            if let Some(fraction) = monitor {
                let limit = fraction * joint.effort_rating;
                r.log(
                    format!("plots/actuators/limits/{}", joint.name).as_str(),
                    &Scalars::new([limit, -limit]),
                )?;
            }
        }
        // The ball forces on the ring as arrows at the ball centres, 0.2 mm per N (500 N is
        // 10 cm), and as components in the base frame.
        let balls: Vec<[f32; 3]> = robot
            .arms
            .iter()
            .map(|arm| v3(&(s.base_from_ring * arm.p_ball_in_ring).coords))
            .collect();
        let arrows: Vec<[f32; 3]> = s.ball_forces_n.iter().map(|f| v3(&(f * 2e-4))).collect();
        r.log(
            "world/robot/ball_forces",
            &Arrows3D::from_vectors(arrows)
                .with_origins(balls)
                .with_colors([[255u8, 160, 0, 255]]),
        )?;
        for (i, arm) in robot.arms.iter().enumerate() {
            r.log(
                format!("plots/reactions/{}_ball_n", arm.ball.name).as_str(),
                &Scalars::new([s.ball_forces_n[i].norm()]),
            )?;
            let f = s.ball_forces_n[i];
            r.log(
                format!("plots/reaction_components/{}_n", arm.ball.name).as_str(),
                &Scalars::new([f.x, f.y, f.z]),
            )?;
            r.log(
                format!("plots/reactions/{}_universal_n", arm.swing.name).as_str(),
                &Scalars::new([s.universal_forces_n[i].norm()]),
            )?;
        }
        for (m, t) in a.muscles.muscles.iter().zip(&s.muscle_tensions_n) {
            r.log(
                format!("plots/muscles/{}", m.name).as_str(),
                &Scalars::new([*t]),
            )?;
        }
        r.log(
            "plots/muscles/total",
            &Scalars::new([s.total_muscle_tension_n()]),
        )?;
        let e = &s.alignment;
        r.log(
            "plots/alignment/translation_mm",
            &Scalars::new([e.translation_m * 1e3]),
        )?;
        r.log(
            "plots/alignment/angulation_deg",
            &Scalars::new([e.angulation_rad.to_degrees()]),
        )?;
        r.log(
            "plots/alignment/rotation_deg",
            &Scalars::new([e.rotation_rad.to_degrees()]),
        )?;
        r.log(
            "plots/alignment/length_mm",
            &Scalars::new([e.length_m * 1e3]),
        )?;
        r.log(
            "plots/loop_residual_mm",
            &Scalars::new([s.loop_residual_m * 1e3]),
        )?;
        Ok(())
    }

    /// Flush everything to the file.
    pub fn finish(self) -> Result<()> {
        self.rec
            .flush_blocking()
            .environment("cannot flush the recording")?;
        Ok(())
    }
}
