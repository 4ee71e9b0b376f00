//! # emtd3-lab
//!
//! What reproduces the paper: the two case studies as presets, figures (SVG and PNG through
//! plotters with a bundled DejaVu Sans font, so no system font library is needed), CSV output and
//! small statistics helpers shared by the examples, benches and integration tests.
//!
//! The lab is the workspace's root package and is not published; `default-members` lists every
//! crate, so a plain `cargo test` at the root tests the whole workspace.
//!
//! ```
//! use emtd3_lab::Case;
//! let case: Case = "1".parse()?;
//! assert_eq!(case.gain_box().high(), [15.0, 15.0, 10.0]);
//! # Ok::<(), emtd3_lab::LabError>(())
//! ```

/// The workspace README, compiled (and, where not marked `no_run`, run) as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

pub mod plot;
pub mod report;
pub mod reproduce;
pub mod stats;
pub mod study;
pub mod tanks;

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use pid_plant::{ClosedLoop, GainBox, paper};

/// Errors of the lab's helpers.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LabError {
    /// A case other than 1 or 2.
    #[error("unknown case {0:?}: expected 1 or 2")]
    UnknownCase(String),
    /// A preset other than `tuned` or `paper`.
    #[error("unknown preset {0:?}: expected tuned or paper")]
    UnknownPreset(String),
    /// A method name not in [`reproduce::METHODS`].
    #[error("unknown method {0:?}: expected one of emtd3, td3, sac, random_search, nelder_mead")]
    UnknownMethod(String),
    /// A budget of interactions that cannot be run (0, or more than memory holds).
    #[error("cannot run {0} interactions")]
    TooManyInteractions(u64),
    /// A plant or loop error.
    #[error(transparent)]
    Plant(#[from] pid_plant::PlantError),
    /// A rule, an identification or a search of `pid-tune` failed (a plant's own error arrives
    /// as [`LabError::Plant`]).
    #[error(transparent)]
    Tuning(pid_tune::TuneError),
    /// A tuning run failed (boxed: the agent's error type is large).
    #[error(transparent)]
    Tune(Box<emtd3::Emtd3Error>),
    /// Shards of different sweeps (case, budget, preset or optimum differ).
    #[error("cannot merge: the partial results are from different sweeps")]
    MergeMismatch,
    /// Nothing to merge.
    #[error("cannot merge: no partial results given")]
    MergeEmpty,
    /// A record present twice (a shard given twice?).
    #[error("cannot merge: {method} seed {seed} appears twice (a shard given twice?)")]
    DuplicateRecord {
        /// The method.
        method: String,
        /// The seed.
        seed: u64,
    },
    /// A method with fewer records than the sweep's seeds (a shard missing?).
    #[error("cannot merge: {method} has {have} of {seeds} seeds (a shard missing?)")]
    MissingRecords {
        /// The method.
        method: String,
        /// Records found.
        have: u64,
        /// Seeds of the sweep.
        seeds: u64,
    },
    /// Reading or writing a file failed.
    #[error("i/o error on {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A JSON file could not be read or written.
    #[error("JSON error on {path}: {source}")]
    Json {
        /// The file.
        path: String,
        /// The cause.
        source: serde_json::Error,
    },
    /// Drawing a figure failed.
    #[error("plotting failed for {path}: {message}")]
    Plot {
        /// The file.
        path: String,
        /// The backend's message.
        message: String,
    },
    /// A command-line flag was wrong.
    #[error("{0}")]
    Args(#[from] lexopt::Error),
    /// A command-line flag's value is out of its domain.
    #[error("--{flag} {value}: expected {expected}")]
    BadFlag {
        /// The flag, without dashes.
        flag: &'static str,
        /// The value given.
        value: String,
        /// What is accepted.
        expected: &'static str,
    },
    /// A required command-line flag is missing.
    #[error("missing argument --{0}")]
    MissingFlag(&'static str),
}

impl From<pid_tune::TuneError> for LabError {
    /// A plant's error that came through a tuner is matched as [`LabError::Plant`].
    fn from(e: pid_tune::TuneError) -> Self {
        match e {
            pid_tune::TuneError::Plant(plant) => LabError::Plant(plant),
            other => LabError::Tuning(other),
        }
    }
}

/// The paper's two case studies (§IV-A and §IV-B): the same loop, two gain boxes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Case {
    /// `[0,15]×[0,15]×[0,10]`.
    I,
    /// `[0,20]³`.
    II,
}

impl Case {
    /// The paper's closed loop (the same for both cases).
    pub fn closed_loop(self) -> Result<ClosedLoop, LabError> {
        Ok(paper::closed_loop()?)
    }
    /// The case's gain box.
    pub fn gain_box(self) -> GainBox {
        match self {
            Case::I => paper::case_i_box(),
            Case::II => paper::case_ii_box(),
        }
    }
    /// `1` or `2`.
    pub fn number(self) -> u8 {
        match self {
            Case::I => 1,
            Case::II => 2,
        }
    }
}

impl FromStr for Case {
    type Err = LabError;
    fn from_str(s: &str) -> Result<Self, LabError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "1" | "i" => Ok(Case::I),
            "2" | "ii" => Ok(Case::II),
            _ => Err(LabError::UnknownCase(s.to_string())),
        }
    }
}

impl fmt::Display for Case {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Case {}", if *self == Case::I { "I" } else { "II" })
    }
}

/// The examples' `main`: on an error, one line `error: …` on stderr and exit status 2 (never a
/// panic or a backtrace).
pub fn exit_on_error<E: fmt::Display>(result: Result<(), E>) {
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
}

/// `println!` for the examples: a closed stdout (`example | head -1`) ends the program quietly
/// with status 0 instead of a panic on the broken pipe; another write error is one line on
/// stderr and status 2.
///
/// ```
/// emtd3_lab::out!("{} runs", 20);
/// ```
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($arg)*) {
            $crate::stdout_failed(e);
        }
    }};
}

/// What [`out!`] does when stdout fails: exit 0 on a closed pipe, else report and exit 2.
pub fn stdout_failed(e: std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    eprintln!("error: writing to stdout: {e}");
    std::process::exit(2);
}

/// For an example that takes no arguments: any argument is refused, with exit status 2.
pub fn no_arguments() {
    if let Some(arg) = std::env::args().nth(1) {
        eprintln!("error: unexpected argument {arg:?} (this example takes none)");
        std::process::exit(2);
    }
}

/// The machine's CPU model (`/proc/cpuinfo`'s first `model name` on Linux) and its logical core
/// count, for benchmark reports: a figure means little without the machine it was measured on.
///
/// ```
/// assert!(!emtd3_lab::machine().is_empty());
/// ```
pub fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("model name").map(|v| v.trim_start_matches([' ', '\t', ':']).to_string()))
        })
        .unwrap_or_else(|| format!("unknown {} CPU", std::env::consts::ARCH));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{model}, {cores} logical cores")
}

/// Creates `dir` (and parents).
pub fn ensure_dir(dir: &Path) -> Result<(), LabError> {
    std::fs::create_dir_all(dir).map_err(|source| LabError::Io { path: dir.display().to_string(), source })
}

/// Writes a CSV file: one header row, then one row per record.
///
/// ```
/// let dir = std::env::temp_dir().join("emtd3-lab-doc-csv");
/// emtd3_lab::write_csv(&dir.join("a.csv"), &["n", "y"], (0..3).map(|n| vec![n as f64, 2.0 * n as f64]))?;
/// assert!(std::fs::read_to_string(dir.join("a.csv")).unwrap().starts_with("n,y\n0,0\n"));
/// # Ok::<(), emtd3_lab::LabError>(())
/// ```
pub fn write_csv(path: &Path, header: &[&str], rows: impl IntoIterator<Item = Vec<f64>>) -> Result<(), LabError> {
    use std::fmt::Write as _;
    let mut out = header.join(",");
    out.push('\n');
    for row in rows {
        let mut first = true;
        for v in row {
            if !first {
                out.push(',');
            }
            first = false;
            let _ = write!(out, "{v}");
        }
        out.push('\n');
    }
    if let Some(parent) = path.parent() {
        ensure_dir(parent)?;
    }
    std::fs::write(path, out).map_err(|source| LabError::Io { path: path.display().to_string(), source })
}

/// Writes a value as pretty JSON.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), LabError> {
    let json = |source| LabError::Json { path: path.display().to_string(), source };
    let text = serde_json::to_string_pretty(value).map_err(json)?;
    if let Some(parent) = path.parent() {
        ensure_dir(parent)?;
    }
    std::fs::write(path, text + "\n").map_err(|source| LabError::Io { path: path.display().to_string(), source })
}
