//! Command-line arguments, dispatch, and the mapping of failures to exit codes
//! (0 success, 1 a check failed or the simulation stopped, 2 bad input, 3 an environment or
//! I/O failure).

use std::io::Write;
use std::path::PathBuf;

use clap::{Parser, Subcommand};
use robot_model::RobotModel;

use robossis::commands::robot_info::RobotReport;
use robossis::error::{Error, Result, ResultExt};

/// Digital twin of the Robossis femur-fracture reduction robot.
///
/// With no command, runs the default scenario (`robossis run`).
#[derive(Debug, Parser)]
#[command(
    name = "robossis",
    version = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("ROBOSSIS_COMMIT"), ")"),
    about,
    long_about = None,
    after_help = "Exit codes: 0 success; 1 a check failed (plan refused, views refused by the \
                  consequence of their uncertainty, final error beyond the scenario's tolerance) \
                  or the simulation stopped; 2 bad input (a scenario, \
                  image, mesh or URDF that is malformed or out of range); 3 an environment or \
                  I/O failure (a file that cannot be written, a viewer that is not there)."
)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the whole pipeline on a scenario: X-rays, detection, triangulation, plan, twin.
    Run {
        /// Scenario file (TOML); the built-in default when left out.
        scenario: Option<PathBuf>,
        /// Report path (default: <outputs.dir>/<scenario>.json).
        #[arg(long, value_name = "OUT.json")]
        report: Option<PathBuf>,
        /// Recording path (default: <outputs.dir>/<scenario>.rrd).
        #[arg(long, value_name = "OUT.rrd")]
        rrd: Option<PathBuf>,
        /// Also write the twin's time series, every step, as CSV (for the MuJoCo cross-check).
        #[arg(long, value_name = "OUT.csv")]
        csv: Option<PathBuf>,
        /// The self-contained HTML report, to send on (default: beside the JSON report, OUT.html).
        #[arg(long, value_name = "OUT.html")]
        html: Option<PathBuf>,
        /// Open the recording in a new rerun viewer when the run ends (`rerun` on the PATH, or
        /// the program in ROBOSSIS_RERUN).
        #[arg(long, conflicts_with = "connect")]
        spawn: bool,
        /// Also stream the recording to a viewer or server listening at this URL, e.g.
        /// rerun+http://127.0.0.1:9876/proxy (`rerun` or `rerun --serve-grpc` listen there).
        #[arg(long, value_name = "URL")]
        connect: Option<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Run even when the estimated run time is beyond its budget (the refusal gives both);
        /// the memory budget always holds.
        #[arg(long)]
        force: bool,
    },
    /// Export for other tools: the model as MuJoCo MJCF, the planned setpoints as CSV, the X-ray
    /// scene as meshes.
    Export {
        #[command(subcommand)]
        command: ExportCommand,
    },
    /// Validate a scenario and its plan without simulating.
    Check {
        /// Scenario file (TOML).
        scenario: Option<PathBuf>,
    },
    /// Write the JSON schema of scenario files (for editors).
    Schema {
        /// Output file (default: standard output).
        #[arg(long, value_name = "OUT.json")]
        out: Option<PathBuf>,
    },
    /// The robot model: geometry, actuators, conditioning, workspace.
    Robot {
        #[command(subcommand)]
        command: RobotCommand,
    },
    /// Fault sweep: faults of every kind at random times over a scenario's plan, each run
    /// through the twin with the safety monitor; prints per kind the share the monitor caught
    /// before a rating or the bone-force limit was reached, the time from fault to stop and the
    /// overshoot after it, and why each miss was missed; writes DIR/NAME.json, NAME.csv and the
    /// HTML report DIR/report.html.
    FaultSweep {
        /// The fault-sweep file (TOML; see scenarios/fault_sweeps/).
        file: PathBuf,
        /// Output folder (default: the base scenario's outputs.dir).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Worker threads (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Force-budget sweep: many scenarios from one base, quasi-static and/or dynamic, in
    /// parallel; writes DIR/cases.csv, summary.json, sweep.json, plots (PNG, SVG) and the HTML
    /// report DIR/report.html.
    ///
    /// Failed cases are rows with their reason; the exit code is 0 once the sweep has run.
    #[command(args_conflicts_with_subcommands = true)]
    Sweep {
        #[command(subcommand)]
        command: Option<SweepCommand>,
        /// The sweep file (TOML; see scenarios/sweep_*.toml).
        sweep: Option<PathBuf>,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Run one slice: the cases with number % N == K - 1 (1 <= K <= N), for job arrays.
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Worker threads (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Load and check the sweep file, print its cases, run nothing.
        #[arg(long)]
        dry_run: bool,
        /// Run even when the estimated time is beyond its budget (the refusal gives both); the
        /// memory budget always holds.
        #[arg(long)]
        force: bool,
    },
    /// C-arm images: render synthetic views, detect the coin and shafts, locate the axes.
    Xray {
        #[command(subcommand)]
        command: XrayCommand,
    },
}

#[derive(Debug, Subcommand)]
enum ExportCommand {
    /// The robot and fragments as MuJoCo MJCF (OUT.xml) and the controller and muscles as JSON
    /// beside it (OUT.json), from the same models the twin uses.
    Mjcf {
        /// Scenario file (TOML); the built-in default when left out.
        scenario: Option<PathBuf>,
        /// Output MJCF file.
        #[arg(long, value_name = "OUT.xml")]
        out: PathBuf,
        /// MuJoCo steps per control step (20: 0.1 ms at the 2 ms control step, where the
        /// cross-check's limits were measured).
        #[arg(long, default_value_t = sim::export::MUJOCO_SUBSTEPS as u32, value_parser = clap::value_parser!(u32).range(1..=1000))]
        substeps: u32,
    },
    /// The planned actuator setpoints and rates at every twin step, as `robossis run` plans them
    /// (imaging included), through the hold.
    Trajectory {
        /// Scenario file (TOML); the built-in default when left out.
        scenario: Option<PathBuf>,
        /// Output CSV file.
        #[arg(long, value_name = "OUT.csv")]
        out: PathBuf,
    },
    /// The X-ray scene as STL meshes in the marker frame (mm) with DIR/scene.json (each body's
    /// attenuation, each view's rig), for another renderer (the gVirtualXray cross-check).
    XrayScene {
        /// Scenario file (TOML); the built-in default when left out.
        scenario: Option<PathBuf>,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
}

#[derive(Debug, Subcommand)]
enum SweepCommand {
    /// Join the output folders of a sweep's shards into one (table, summary, plots).
    Merge {
        /// The shards' output folders.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// Output folder of the merged sweep.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
}

#[derive(Debug, Subcommand)]
enum XrayCommand {
    /// Render a scenario's two views: DIR/view1.png, view1.json, view2.png, view2.json (and,
    /// with a distorting intensifier, the calibration-grid shot DIR/grid.png, grid.json).
    Render {
        /// Scenario file (TOML); the built-in default when left out.
        scenario: Option<PathBuf>,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Detect the coin and both shaft centrelines in one view (reads IMAGE.json beside it):
    /// reports whatever it finds, each item with its quality figures or the reason it is refused.
    Detect {
        /// 16-bit grayscale transmission PNG.
        image: PathBuf,
        /// Write an overlay PNG of what was detected.
        #[arg(long, value_name = "OUT.png")]
        overlay: Option<PathBuf>,
        /// Write the whole detection as JSON to OUT.json, or to standard output with `-`
        /// (else, and besides a file, a short summary is printed).
        #[arg(long, value_name = "OUT.json")]
        json: Option<PathBuf>,
        /// Length of diaphysis from each fracture end over which the shaft axis is fitted, mm
        /// at the isocentre (a scenario's `femur.axis_fit_length_mm`).
        #[arg(long, value_name = "MM", default_value_t = 60.0)]
        axis_fit_mm: f64,
        /// What must be found for exit 0 (the report lists whatever is found either way):
        /// `coin` for a calibration shot, `fragments` (both), `all`, or one fragment
        /// (`proximal`, `distal`), which may be alone in the field.
        #[arg(long, value_enum, default_value = "all")]
        need: NeedArg,
        /// Undo an image intensifier's distortion first, with the calibration `xray calibrate`
        /// wrote.
        #[arg(long, value_name = "CALIBRATION.json")]
        distortion: Option<PathBuf>,
    },
    /// Triangulate both shaft axes, in the marker frame, from two views.
    Locate {
        /// First view PNG (with its sidecar).
        view1: PathBuf,
        /// Second view PNG (with its sidecar).
        view2: PathBuf,
        /// Triangulation method.
        #[arg(long, value_enum, default_value = "perspective")]
        method: MethodArg,
        /// Write the whole result as JSON to OUT.json, or to standard output with `-` (else,
        /// and besides a file, a short summary is printed).
        #[arg(long, value_name = "OUT.json")]
        json: Option<PathBuf>,
        /// Length of diaphysis from each fracture end over which the shaft axes are fitted, mm
        /// at the isocentre (a scenario's `femur.axis_fit_length_mm`).
        #[arg(long, value_name = "MM", default_value_t = 60.0)]
        axis_fit_mm: f64,
        /// Undo an image intensifier's distortion in both views first, with the calibration
        /// `xray calibrate` wrote.
        #[arg(long, value_name = "CALIBRATION.json")]
        distortion: Option<PathBuf>,
        /// A fragment's closed surface as segmented from the patient's CT (STL, any frame),
        /// given twice: the proximal then the distal fragment. Each is registered to both views
        /// and the JSON gains `registration` and `correction` (the rigid motion, marker frame,
        /// that takes the distal fragment to the default scenario's target).
        #[arg(long = "fragment-mesh", value_name = "FRAGMENT.stl")]
        fragment_mesh: Vec<PathBuf>,
        /// The unit of the STL files.
        #[arg(long, value_enum, default_value = "mm")]
        mesh_unit: MeshUnit,
        /// The CT's voxel the meshes were segmented on, mm.
        #[arg(long, value_name = "MM", default_value_t = 0.75)]
        ct_voxel_mm: f64,
        /// The intact femur that fixes the target (with --fragment-mesh): the contralateral
        /// femur, a closed STL in the OpenSim left-femur frame, metres, mirrored into the
        /// patient's side (as a scenario's `plan.template_mesh`). Left out: the default
        /// scenario's target.
        #[arg(long, value_name = "INTACT.stl")]
        template: Option<PathBuf>,
        /// Registration's views' poses (with --fragment-mesh): the coins' readings as they are,
        /// or each refined with the fragments.
        #[arg(long, value_enum, default_value = "coin")]
        view_poses: ViewPosesArg,
    },
    /// Fit an image intensifier's distortion (pincushion, S-distortion, their centre) to a shot
    /// of a calibration grid (steel beads on a square lattice on the input face, reads
    /// IMAGE.json beside it); exit 1 when the fit is refused, with the figure.
    Calibrate {
        /// 16-bit grayscale transmission PNG of the grid alone.
        image: PathBuf,
        /// The lattice pitch, mm.
        #[arg(long, value_name = "MM", default_value_t = 10.0)]
        pitch_mm: f64,
        /// The beads' diameter, mm.
        #[arg(long, value_name = "MM", default_value_t = 2.0)]
        bead_mm: f64,
        /// The plate's lattice turn against the detector's rows, deg (counter-clockwise as
        /// seen): the corrected image keeps the plate's orientation.
        #[arg(
            long,
            value_name = "DEG",
            default_value_t = 0.0,
            allow_negative_numbers = true
        )]
        turn_deg: f64,
        /// Write the calibration as JSON (else it is printed); `detect` and `locate` take it
        /// with `--distortion`.
        #[arg(long, value_name = "OUT.json")]
        json: Option<PathBuf>,
    },
    /// Thin a binary mask to a skeleton (a debugging aid for the Python cross-checks).
    #[command(hide = true)]
    Skeleton(SkeletonArgs),
}

/// Thin a binary mask to its skeleton with the detector's thinning (for cross-checks).
#[derive(Debug, clap::Args)]
struct SkeletonArgs {
    /// 8-bit PNG, non-zero = foreground.
    mask: PathBuf,
    /// Output PNG (255 on the skeleton).
    #[arg(long, value_name = "OUT.png")]
    out: PathBuf,
}

/// What `xray detect` must find.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum NeedArg {
    /// The coin: the view angle and the scale.
    Coin,
    /// Both fragments' centrelines.
    Fragments,
    /// The coin and both fragments.
    All,
    /// The proximal fragment's centreline (with the distal one, or alone in the field).
    Proximal,
    /// The distal fragment's centreline (with the proximal one, or alone in the field).
    Distal,
}

/// Triangulation methods on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    /// The paper's parallel-projection method (equal-Y points).
    Paper,
    /// Back-projected planes through each view's source.
    Perspective,
}

/// Where registration takes the views' poses from.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum ViewPosesArg {
    /// Each coin's reading refined with the fragments (the coin's fit as a prior).
    Refined,
    /// Each coin's reading as it is.
    Coin,
}

impl From<ViewPosesArg> for sim::scenario::ViewPoses {
    fn from(v: ViewPosesArg) -> Self {
        match v {
            ViewPosesArg::Refined => Self::Refined,
            ViewPosesArg::Coin => Self::Coin,
        }
    }
}

/// The length unit of STL files.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MeshUnit {
    /// Millimetres (what CT segmentation tools write).
    Mm,
    /// Metres.
    M,
}

#[derive(Debug, Subcommand)]
enum RobotCommand {
    /// Geometry, actuators with ratings, home pose, conditioning at home and workspace extents.
    Info {
        /// URDF to load instead of the shipped urdf/robossis.urdf.
        #[arg(long, value_name = "PATH")]
        urdf: Option<PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// Output that fails to write (a full disk) is an I/O failure, reported once; a closed pipe
/// (`robossis ... | head`) is not a failure.
fn print(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other.environment("cannot write to standard output"),
    }
}

/// Run one parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        None => run_command(
            RunPaths::default(),
            false,
            false,
            robossis::commands::run::Viewer::None,
        ),
        Some(Command::Run {
            scenario,
            report,
            rrd,
            csv,
            html,
            spawn,
            connect,
            quiet,
            force,
        }) => {
            let viewer = match (spawn, connect) {
                (true, _) => robossis::commands::run::Viewer::Spawn,
                (false, Some(url)) => robossis::commands::run::Viewer::Connect(url),
                (false, None) => robossis::commands::run::Viewer::None,
            };
            run_command(
                RunPaths {
                    scenario,
                    report,
                    rrd,
                    csv,
                    html,
                },
                quiet,
                force,
                viewer,
            )
        }
        Some(Command::Export {
            command:
                ExportCommand::Mjcf {
                    scenario,
                    out,
                    substeps,
                },
        }) => print(
            &(robossis::commands::export::mjcf(scenario.as_deref(), &out, substeps as usize)?
                + "\n"),
        ),
        Some(Command::Export {
            command: ExportCommand::Trajectory { scenario, out },
        }) => print(&(robossis::commands::export::trajectory(scenario.as_deref(), &out)? + "\n")),
        Some(Command::Export {
            command: ExportCommand::XrayScene { scenario, out },
        }) => print(&(robossis::commands::export::xray_scene(scenario.as_deref(), &out)? + "\n")),
        Some(Command::Check { scenario }) => {
            let text = robossis::commands::run::check(scenario.as_deref())?;
            print(&text)
        }
        Some(Command::Schema { out }) => {
            let schema = robossis::pipeline::scenario_file::schema();
            let text =
                serde_json::to_string_pretty(&schema).environment("cannot serialize")? + "\n";
            match out {
                None => print(&text),
                Some(path) => imaging::io::write_atomic(&path, text.as_bytes())
                    .environment("cannot write the schema"),
            }
        }
        Some(Command::Robot {
            command: RobotCommand::Info { urdf, json },
        }) => robot_info(urdf, json),
        Some(Command::Xray { command }) => xray(command),
        Some(Command::FaultSweep {
            file,
            out,
            threads,
            quiet,
        }) => print(
            &(robossis::commands::fault_sweep::run(
                &robossis::commands::fault_sweep::FaultSweepArgs {
                    file,
                    out,
                    threads,
                    progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
                },
            )? + "\n"),
        ),
        Some(Command::Sweep {
            command: Some(SweepCommand::Merge { shards, out }),
            ..
        }) => print(&(robossis::commands::sweep::merge(&shards, &out)? + "\n")),
        Some(Command::Sweep {
            command: None,
            sweep,
            out,
            shard,
            threads,
            quiet,
            dry_run,
            force,
        }) => {
            if dry_run {
                let path = sweep.ok_or_else(|| {
                    Error::bad_input("robossis sweep --dry-run needs a sweep file")
                })?;
                return print(&(robossis::commands::sweep::dry_run(&path)? + "\n"));
            }
            let missing = |what: &str| {
                Error::bad_input(format!(
                    "robossis sweep needs {what}: robossis sweep SWEEP.toml --out DIR"
                ))
            };
            let args = robossis::commands::sweep::SweepArgs {
                sweep: sweep.ok_or_else(|| missing("a sweep file"))?,
                out: out.ok_or_else(|| missing("--out DIR"))?,
                shard: shard
                    .map(|s| robossis::commands::sweep::spec::parse_shard(&s))
                    .transpose()
                    .map_err(Error::bad_input)?,
                threads,
                force,
                progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
            };
            print(&(robossis::commands::sweep::run(&args)? + "\n"))
        }
    }
}

/// The files of `robossis run`.
#[derive(Default)]
struct RunPaths {
    scenario: Option<PathBuf>,
    report: Option<PathBuf>,
    rrd: Option<PathBuf>,
    csv: Option<PathBuf>,
    html: Option<PathBuf>,
}

fn run_command(
    paths: RunPaths,
    quiet: bool,
    force: bool,
    viewer: robossis::commands::run::Viewer,
) -> Result<()> {
    let args = robossis::commands::run::RunArgs {
        scenario: paths.scenario,
        report: paths.report,
        rrd: paths.rrd,
        csv: paths.csv,
        html: paths.html,
        viewer,
        force,
        progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let summary = robossis::commands::run::run(&args)?;
    print(&summary)
}

/// The detection options of `--axis-fit-mm`, checked.
fn detect_options(axis_fit_mm: f64) -> Result<imaging::DetectOptions> {
    if !(20.0..=150.0).contains(&axis_fit_mm) {
        return Err(Error::bad_input(format!(
            "--axis-fit-mm {axis_fit_mm}: allowed is 20 to 150"
        )));
    }
    Ok(imaging::DetectOptions {
        axis_fit_length_mm: axis_fit_mm,
        ..imaging::DetectOptions::default()
    })
}

fn print_json(value: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string_pretty(value).environment("cannot serialize")?;
    print(&(text + "\n"))
}

/// Where `--json` sends the record: `(file, to standard output)`, `-` being standard output.
fn json_target(json: Option<PathBuf>) -> (Option<PathBuf>, bool) {
    match json {
        Some(path) if path.as_os_str() == "-" => (None, true),
        other => (other, false),
    }
}

/// The record as JSON on standard output (`--json -`), else the short summary.
fn print_record(
    value: &serde_json::Value,
    to_stdout: bool,
    summary: fn(&serde_json::Value) -> String,
) -> Result<()> {
    if to_stdout {
        print_json(value)
    } else {
        print(&summary(value))
    }
}

fn xray(command: XrayCommand) -> Result<()> {
    match command {
        XrayCommand::Render { scenario, out } => {
            let dir = scenario.as_deref().and_then(std::path::Path::parent);
            let (loaded, _) = robossis::pipeline::scenario_file::load(scenario.as_deref())?;
            let views = robossis::commands::xray::render_views(&loaded, dir, &out)?;
            let lines: Vec<String> = views
                .iter()
                .map(|v| format!("wrote {} (+ .json)", v.path.display()))
                .collect();
            print(&(lines.join("\n") + "\n"))
        }
        XrayCommand::Detect {
            image,
            overlay,
            json,
            axis_fit_mm,
            need,
            distortion,
        } => {
            let options = detect_options(axis_fit_mm)?;
            let calibration = distortion
                .as_deref()
                .map(robossis::commands::xray::read_calibration)
                .transpose()?;
            let need = match need {
                NeedArg::Coin => robossis::commands::xray::Need::Coin,
                NeedArg::Fragments => robossis::commands::xray::Need::Fragments,
                NeedArg::All => robossis::commands::xray::Need::All,
                NeedArg::Proximal => {
                    robossis::commands::xray::Need::Fragment(imaging::Holder::Proximal)
                }
                NeedArg::Distal => {
                    robossis::commands::xray::Need::Fragment(imaging::Holder::Distal)
                }
            };
            let (file, to_stdout) = json_target(json);
            let (value, unmet) = robossis::commands::xray::detect_command(
                &image,
                overlay.as_deref(),
                file.as_deref(),
                &options,
                need,
                calibration.as_ref(),
            )?;
            print_record(&value, to_stdout, robossis::sinks::xray_summary::detect)?;
            unmet.map_or(Ok(()), Err)
        }
        XrayCommand::Locate {
            view1,
            view2,
            method,
            json,
            axis_fit_mm,
            distortion,
            fragment_mesh,
            mesh_unit,
            ct_voxel_mm,
            template,
            view_poses,
        } => {
            if template.is_some() && fragment_mesh.is_empty() {
                return Err(Error::bad_input(
                    "--template fixes the target of a registration: give the fragments' meshes too (--fragment-mesh PROXIMAL.stl --fragment-mesh DISTAL.stl)",
                ));
            }
            let meshes = match fragment_mesh.as_slice() {
                [] => None,
                [p, d] => {
                    let voxel = (imaging::register::ct::VOXEL_RANGE_M.0 * 1e3
                        ..=imaging::register::ct::VOXEL_RANGE_M.1 * 1e3)
                        .contains(&ct_voxel_mm)
                        .then_some(ct_voxel_mm * 1e-3)
                        .ok_or_else(|| {
                            Error::bad_input(format!(
                                "--ct-voxel-mm {ct_voxel_mm}: allowed {} to {} mm",
                                imaging::register::ct::VOXEL_RANGE_M.0 * 1e3,
                                imaging::register::ct::VOXEL_RANGE_M.1 * 1e3
                            ))
                        })?;
                    Some(robossis::commands::xray_meshes::FragmentMeshes {
                        meshes: [p.as_path(), d.as_path()],
                        metres_per_unit: match mesh_unit {
                            MeshUnit::Mm => 1e-3,
                            MeshUnit::M => 1.0,
                        },
                        ct_voxel_m: voxel,
                        axis_fit_m: axis_fit_mm * 1e-3,
                        template: template.as_deref(),
                        view_poses: view_poses.into(),
                    })
                }
                other => {
                    return Err(Error::bad_input(format!(
                        "--fragment-mesh given {} times: give it twice, the proximal fragment's mesh then the distal one's",
                        other.len()
                    )));
                }
            };
            let options = detect_options(axis_fit_mm)?;
            let calibration = distortion
                .as_deref()
                .map(robossis::commands::xray::read_calibration)
                .transpose()?;
            let method = match method {
                MethodArg::Paper => imaging::Method::Paper,
                MethodArg::Perspective => imaging::Method::Perspective,
            };
            let (file, to_stdout) = json_target(json);
            let value = robossis::commands::xray::locate_command(
                [&view1, &view2],
                method,
                file.as_deref(),
                &options,
                calibration.as_ref(),
                meshes.as_ref(),
            )?;
            print_record(&value, to_stdout, robossis::sinks::xray_summary::locate)
        }
        XrayCommand::Calibrate {
            image,
            pitch_mm,
            bead_mm,
            turn_deg,
            json,
        } => {
            let plate = imaging::calibrate::GridPlate {
                pitch_mm,
                bead_diameter_mm: bead_mm,
                offset_mm: [0.0, 0.0],
                // v runs down: counter-clockwise as seen is negative in (u, v).
                rotation_rad: -turn_deg.to_radians(),
            };
            let value =
                robossis::commands::xray::calibrate_command(&image, &plate, json.as_deref())?;
            if json.is_none() {
                print_json(&value)
            } else {
                Ok(())
            }
        }
        XrayCommand::Skeleton(args) => {
            robossis::commands::xray::skeleton_command(&args.mask, &args.out)
        }
    }
}

fn load_robot(urdf: Option<&PathBuf>) -> Result<(RobotModel, String)> {
    match urdf {
        Some(path) => RobotModel::from_urdf(path)
            .map(|m| (m, path.display().to_string()))
            .bad_input("cannot load the robot"),
        None => RobotModel::robossis()
            .map(|m| (m, "urdf/robossis.urdf (built in)".to_string()))
            .bad_input("the built-in URDF does not compile"),
    }
}

fn robot_info(urdf: Option<PathBuf>, json: bool) -> Result<()> {
    let (model, source) = load_robot(urdf.as_ref())?;
    let report = RobotReport::new(&model, &source)
        .bad_input("cannot evaluate the robot at its home pose")?;
    if json {
        let text =
            serde_json::to_string_pretty(&report).environment("cannot serialize the report")?;
        print(&(text + "\n"))
    } else {
        print(&report.table())
    }
}
