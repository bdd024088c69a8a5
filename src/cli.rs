//! Command-line arguments, dispatch, and the mapping of failures to exit codes
//! (0 success, 1 a check failed or the simulation stopped, 2 bad input, 3 an environment or
//! I/O failure).

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use robot_model::RobotModel;

use crate::robot_info::RobotReport;

/// Digital twin of the Robossis femur-fracture reduction robot.
///
/// With no command, runs the default scenario (`robossis run`).
#[derive(Debug, Parser)]
#[command(
    name = "robossis",
    version,
    about,
    long_about = None,
    after_help = "Exit codes: 0 success; 1 a check failed (plan refused, final error beyond the \
                  scenario's tolerance) or the simulation stopped; 2 bad input (a scenario, \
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
    },
    /// Export for other tools: the model as MuJoCo MJCF, the planned setpoints as CSV.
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
    /// Force-budget sweep: many scenarios from one base, quasi-static and/or dynamic, in
    /// parallel; writes DIR/cases.csv, summary.json, sweep.json and plots (PNG, SVG).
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
    /// Render a scenario's two views: DIR/view1.png, view1.json, view2.png, view2.json.
    Render {
        /// Scenario file (TOML); the built-in default when left out.
        scenario: Option<PathBuf>,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Detect the coin and both shaft centrelines in one view (reads IMAGE.json beside it).
    Detect {
        /// 16-bit grayscale transmission PNG.
        image: PathBuf,
        /// Write an overlay PNG of what was detected.
        #[arg(long, value_name = "OUT.png")]
        overlay: Option<PathBuf>,
        /// Write the detection as JSON (else it is printed).
        #[arg(long, value_name = "OUT.json")]
        json: Option<PathBuf>,
        /// Length of diaphysis from each fracture end over which the shaft axis is fitted, mm
        /// at the isocentre (a scenario's `femur.axis_fit_length_mm`).
        #[arg(long, value_name = "MM", default_value_t = 60.0)]
        axis_fit_mm: f64,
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
        /// Write the result as JSON (else it is printed).
        #[arg(long, value_name = "OUT.json")]
        json: Option<PathBuf>,
        /// Length of diaphysis from each fracture end over which the shaft axes are fitted, mm
        /// at the isocentre (a scenario's `femur.axis_fit_length_mm`).
        #[arg(long, value_name = "MM", default_value_t = 60.0)]
        axis_fit_mm: f64,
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

/// Triangulation methods on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    /// The paper's parallel-projection method (equal-Y points).
    Paper,
    /// Back-projected planes through each view's source.
    Perspective,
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

/// Why a command failed, and so which exit code it ends with.
#[derive(Debug)]
pub enum Failure {
    /// The input was malformed or out of range (exit code 2).
    BadInput(anyhow::Error),
    /// The input was fine but a check failed, or the simulation stopped (exit code 1).
    CheckFailed(anyhow::Error),
    /// The environment failed: a file could not be written, a viewer is missing (exit code 3).
    Environment(anyhow::Error),
}

impl Failure {
    /// The error to print.
    pub fn error(&self) -> &anyhow::Error {
        match self {
            Failure::BadInput(e) | Failure::CheckFailed(e) | Failure::Environment(e) => e,
        }
    }

    /// The process exit code.
    pub fn exit_code(&self) -> u8 {
        match self {
            Failure::BadInput(_) => 2,
            Failure::CheckFailed(_) => 1,
            Failure::Environment(_) => 3,
        }
    }
}

/// Output that fails to write (a full disk) is an I/O failure, reported once; a closed pipe
/// (`robossis ... | head`) is not a failure.
fn print(text: &str) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other
            .context("cannot write to standard output")
            .map_err(Failure::Environment),
    }
}

/// Run one parsed command line.
pub fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        None => run_command(None, None, None, None, false, crate::run::Viewer::None),
        Some(Command::Run {
            scenario,
            report,
            rrd,
            csv,
            spawn,
            connect,
            quiet,
        }) => {
            let viewer = match (spawn, connect) {
                (true, _) => crate::run::Viewer::Spawn,
                (false, Some(url)) => crate::run::Viewer::Connect(url),
                (false, None) => crate::run::Viewer::None,
            };
            run_command(scenario, report, rrd, csv, quiet, viewer)
        }
        Some(Command::Export {
            command: ExportCommand::Mjcf { scenario, out },
        }) => print(&(crate::export::mjcf(scenario.as_deref(), &out)? + "\n")),
        Some(Command::Export {
            command: ExportCommand::Trajectory { scenario, out },
        }) => print(&(crate::export::trajectory(scenario.as_deref(), &out)? + "\n")),
        Some(Command::Check { scenario }) => {
            let text = crate::run::check(scenario.as_deref())?;
            print(&text)
        }
        Some(Command::Schema { out }) => {
            let schema = schemars::schema_for!(sim::scenario::Scenario);
            let text = serde_json::to_string_pretty(&schema)
                .context("cannot serialize")
                .map_err(Failure::Environment)?
                + "\n";
            match out {
                None => print(&text),
                Some(path) => imaging::io::write_atomic(&path, text.as_bytes())
                    .context("cannot write the schema")
                    .map_err(Failure::Environment),
            }
        }
        Some(Command::Robot {
            command: RobotCommand::Info { urdf, json },
        }) => robot_info(urdf, json),
        Some(Command::Xray { command }) => xray(command),
        Some(Command::Sweep {
            command: Some(SweepCommand::Merge { shards, out }),
            ..
        }) => print(&(crate::sweep::merge(&shards, &out)? + "\n")),
        Some(Command::Sweep {
            command: None,
            sweep,
            out,
            shard,
            threads,
            quiet,
            dry_run,
        }) => {
            if dry_run {
                let path = sweep.ok_or_else(|| {
                    Failure::BadInput(anyhow::anyhow!(
                        "robossis sweep --dry-run needs a sweep file"
                    ))
                })?;
                return print(&(crate::sweep::dry_run(&path)? + "\n"));
            }
            let missing = |what: &str| {
                Failure::BadInput(anyhow::anyhow!(
                    "robossis sweep needs {what}: robossis sweep SWEEP.toml --out DIR"
                ))
            };
            let args = crate::sweep::SweepArgs {
                sweep: sweep.ok_or_else(|| missing("a sweep file"))?,
                out: out.ok_or_else(|| missing("--out DIR"))?,
                shard: shard
                    .map(|s| crate::sweep::spec::parse_shard(&s))
                    .transpose()
                    .map_err(|e| Failure::BadInput(anyhow::anyhow!(e)))?,
                threads,
                progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
            };
            print(&(crate::sweep::run(&args)? + "\n"))
        }
    }
}

fn run_command(
    scenario: Option<PathBuf>,
    report: Option<PathBuf>,
    rrd: Option<PathBuf>,
    csv: Option<PathBuf>,
    quiet: bool,
    viewer: crate::run::Viewer,
) -> Result<(), Failure> {
    let args = crate::run::RunArgs {
        scenario,
        report,
        rrd,
        csv,
        viewer,
        progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let summary = crate::run::run(&args)?;
    print(&summary)
}

/// The detection options of `--axis-fit-mm`, checked.
fn detect_options(axis_fit_mm: f64) -> Result<imaging::DetectOptions, Failure> {
    if !(20.0..=150.0).contains(&axis_fit_mm) {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--axis-fit-mm {axis_fit_mm}: allowed is 20 to 150"
        )));
    }
    Ok(imaging::DetectOptions {
        axis_fit_length_mm: axis_fit_mm,
    })
}

fn print_json(value: &serde_json::Value) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value)
        .context("cannot serialize")
        .map_err(Failure::Environment)?;
    print(&(text + "\n"))
}

fn xray(command: XrayCommand) -> Result<(), Failure> {
    match command {
        XrayCommand::Render { scenario, out } => {
            let dir = scenario.as_deref().and_then(std::path::Path::parent);
            let (loaded, _) =
                crate::scenario_file::load(scenario.as_deref()).map_err(Failure::BadInput)?;
            let views = crate::xray::render_views(&loaded, dir, &out)?;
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
        } => {
            let options = detect_options(axis_fit_mm)?;
            let value =
                crate::xray::detect_command(&image, overlay.as_deref(), json.as_deref(), &options)?;
            if json.is_none() {
                print_json(&value)
            } else {
                Ok(())
            }
        }
        XrayCommand::Locate {
            view1,
            view2,
            method,
            json,
            axis_fit_mm,
        } => {
            let options = detect_options(axis_fit_mm)?;
            let method = match method {
                MethodArg::Paper => imaging::Method::Paper,
                MethodArg::Perspective => imaging::Method::Perspective,
            };
            let value =
                crate::xray::locate_command([&view1, &view2], method, json.as_deref(), &options)?;
            if json.is_none() {
                print_json(&value)
            } else {
                Ok(())
            }
        }
        XrayCommand::Skeleton(args) => crate::xray::skeleton_command(&args.mask, &args.out),
    }
}

fn load_robot(urdf: Option<&PathBuf>) -> Result<(RobotModel, String), Failure> {
    match urdf {
        Some(path) => RobotModel::from_urdf(path)
            .map(|m| (m, path.display().to_string()))
            .context("cannot load the robot")
            .map_err(Failure::BadInput),
        None => RobotModel::robossis()
            .map(|m| (m, "urdf/robossis.urdf (built in)".to_string()))
            .context("the built-in URDF does not compile")
            .map_err(Failure::BadInput),
    }
}

fn robot_info(urdf: Option<PathBuf>, json: bool) -> Result<(), Failure> {
    let (model, source) = load_robot(urdf.as_ref())?;
    let report = RobotReport::new(&model, &source)
        .context("cannot evaluate the robot at its home pose")
        .map_err(Failure::BadInput)?;
    if json {
        let text = serde_json::to_string_pretty(&report)
            .context("cannot serialize the report")
            .map_err(Failure::Environment)?;
        print(&(text + "\n"))
    } else {
        print(&report.table())
    }
}
