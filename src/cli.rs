//! Command-line arguments, dispatch, and the mapping of failures to exit codes
//! (0 success, 1 a check failed, 2 bad input).

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use robot_model::RobotModel;

use crate::robot_info::RobotReport;

/// Digital twin of the Robossis femur-fracture reduction robot.
///
/// With no command, prints the report of the shipped robot (`robossis robot info`).
#[derive(Debug, Parser)]
#[command(name = "robossis", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The robot model: geometry, actuators, conditioning, workspace.
    Robot {
        #[command(subcommand)]
        command: RobotCommand,
    },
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
    /// The input was fine but a check failed (exit code 1).
    CheckFailed(anyhow::Error),
}

impl Failure {
    /// The error to print.
    pub fn error(&self) -> &anyhow::Error {
        match self {
            Failure::BadInput(e) | Failure::CheckFailed(e) => e,
        }
    }

    /// The process exit code.
    pub fn exit_code(&self) -> u8 {
        match self {
            Failure::BadInput(_) => 2,
            Failure::CheckFailed(_) => 1,
        }
    }
}

/// Output that fails to write (a closed pipe, a full disk) is an I/O failure, reported once.
fn print(text: &str) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("cannot write to standard output")
        .map_err(Failure::CheckFailed)
}

/// Run one parsed command line.
pub fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        None => robot_info(None, false),
        Some(Command::Robot {
            command: RobotCommand::Info { urdf, json },
        }) => robot_info(urdf, json),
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
            .map_err(Failure::CheckFailed)?;
        print(&(text + "\n"))
    } else {
        print(&report.table())
    }
}
