//! The paper's analytic studies (§VI-D): Fig. 5a, 5b, 5c and the five-waypoint comparison,
//! as library code behind `secmpc paper` and `tests/paper.rs`.
//!
//! | study | type | what |
//! |---|---|---|
//! | `fig5a` | [`needle::Fig5a`] | timing-optimal 2-D paths through two aligned waypoints: straight through vs looping back |
//! | `fig5b` | [`approach::Fig5b`] | 1-D acceleration: SECMPC closed loop vs a clipped critically damped regulator |
//! | `fig5c` | [`approach::Fig5c`] | 1-D time to go over the start position: exact for SECMPC, to 1 % decay for the regulator |
//! | `hunting` | [`hunting::Hunting`] | total time through 5 perturbed waypoints, full sequence vs five one-phase approaches |
//!
//! Each study is a value implementing [`Study`]: its figure, the data behind it as CSV
//! tables, a JSON summary and a text report. [`write`] puts the PNG, SVG and CSV files into a
//! directory. The module docs of each study give its parameters, units and how it differs
//! from the authors' set-up (`MarcToussaint/22-SecMPC`).
//!
//! ```no_run
//! use secmpc::paper::{self, Study, approach::Fig5c};
//!
//! let study = Fig5c::run(1.0)?;
//! let files = paper::write(&study, std::path::Path::new("out/paper"))?;
//! println!("{}wrote {} files", study.describe(), files.len());
//! # Ok::<(), paper::PaperError>(())
//! ```

pub mod approach;
pub mod hunting;
pub mod needle;
pub mod plot;
mod table;

use std::path::{Path, PathBuf};

use secmpc_runtime::controller::{CycleError, SetupError};
use secmpc_runtime::nlp::Status;
use secmpc_runtime::problems::timing::TimingError;
use secmpc_runtime::spline::SplineError;

pub use table::Table;

/// Why a study could not be run or written.
#[derive(Debug, thiserror::Error)]
pub enum PaperError {
    /// A file or directory could not be written.
    #[error("cannot write `{}`: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A figure could not be rendered or written.
    #[error("cannot render `{}`: {message}", path.display())]
    Plot {
        /// The file.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// The embedded font could not be loaded.
    #[error("the embedded font cannot be loaded")]
    Font,
    /// A generated program did not compile.
    #[error("a generated program does not compile:\n{0}")]
    Compile(#[from] crate::CompileError),
    /// The controller could not be built.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The controller rejected an observation.
    #[error(transparent)]
    Cycle(#[from] CycleError),
    /// The timing problem rejected its input.
    #[error(transparent)]
    Timing(#[from] TimingError),
    /// A spline could not be evaluated.
    #[error(transparent)]
    Spline(#[from] SplineError),
    /// A solve that the study needs did not converge.
    #[error("{what} did not converge ({})", status.as_str())]
    NotConverged {
        /// Which problem.
        what: &'static str,
        /// Its status.
        status: Status,
    },
    /// A closed loop did not finish within its time limit.
    #[error("a closed loop did not reach its last waypoint within {time} s")]
    DidNotFinish {
        /// The limit [s].
        time: f64,
    },
    /// Invalid study parameters.
    #[error("invalid parameters: {0}")]
    Invalid(&'static str),
}

/// A study's results, ready to be written and reported.
pub trait Study {
    /// The file stem of its figure (`fig5a`, …).
    fn name(&self) -> &'static str;
    /// The figure.
    fn figure(&self) -> plot::Figure;
    /// The data behind the figure: `(file stem, table)` pairs.
    fn tables(&self) -> Vec<(String, Table)>;
    /// The key numbers as JSON.
    fn summary(&self) -> serde_json::Value;
    /// The key numbers as text (ends with a newline).
    fn describe(&self) -> String;
}

/// Writes the study's figure (`NAME.png`, `NAME.svg`) and tables (`STEM.csv`) into `dir`
/// (created if missing) and returns the paths written.
///
/// # Errors
/// The directory cannot be created, or a file cannot be written or rendered.
pub fn write(study: &dyn Study, dir: &Path) -> Result<Vec<PathBuf>, PaperError> {
    std::fs::create_dir_all(dir).map_err(|source| PaperError::Io { path: dir.to_path_buf(), source })?;
    let mut files = study.figure().save(dir, study.name())?;
    for (stem, table) in study.tables() {
        let path = dir.join(format!("{stem}.csv"));
        table.write(&path)?;
        files.push(path);
    }
    Ok(files)
}
