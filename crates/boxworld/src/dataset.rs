//! A dataset of transitions `(s, a, s')`: what a behaviour policy collected on the
//! real dynamics, kept in memory as flat arrays and on disk as a CSV file.
//!
//! # The file format
//!
//! UTF-8 text, one transition per line, comma-separated, with one header line that
//! names the columns and so fixes the state dimension `d`:
//!
//! ```text
//! s0,s1,a0,a1,s0_next,s1_next
//! 0.1,0.12,0.05,-0.02,0.1503,0.0991
//! ```
//!
//! that is `s0 … s{d−1}`, `a0 … a{d−1}`, `s0_next … s{d−1}_next`. Numbers are
//! written in Rust's shortest form that reads back to the same `f32`, so a file
//! written and read again holds exactly the same numbers. Every value must be
//! finite. Reading reports the first bad line and column. Writing goes to a
//! temporary file beside the target that is renamed over it once complete, so a
//! crash never leaves a partial file under the dataset's name.

use std::fmt::Write as _;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// What went wrong reading, writing or extending a dataset.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line of the file is not what the format says.
    #[error("{source_name}:{line}: {problem}")]
    Format {
        /// The file (or the name the reader was given).
        source_name: String,
        /// The 1-based line number.
        line: usize,
        /// What is wrong with it, naming the column.
        problem: String,
    },
    /// A transition pushed had the wrong length or a non-finite value.
    #[error("transition argument `{argument}`: {problem}")]
    Transition {
        /// `s`, `a` or `s_next`.
        argument: &'static str,
        /// What is wrong with it.
        problem: String,
    },
}

/// Transitions `(s, a, s')` in `d` dimensions, in the order they were collected.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Transitions {
    d: usize,
    states: Vec<f32>,
    actions: Vec<f32>,
    next_states: Vec<f32>,
}

impl Transitions {
    /// An empty dataset of `d`-dimensional states and actions.
    pub fn new(d: usize) -> Self {
        Self { d, ..Self::default() }
    }

    /// The dimension `d`.
    pub fn dim(&self) -> usize {
        self.d
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.states.len() / self.d.max(1)
    }

    /// Whether it holds no transition.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The states `s`, flat `N × d`.
    pub fn states(&self) -> &[f32] {
        &self.states
    }

    /// The actions `a`, flat `N × d`.
    pub fn actions(&self) -> &[f32] {
        &self.actions
    }

    /// The next states `s'`, flat `N × d`.
    pub fn next_states(&self) -> &[f32] {
        &self.next_states
    }

    /// Appends every transition of a batch step: `states`, `actions` and
    /// `next_states` are flat `N × d` (for the box world: the positions before the
    /// step, the actions, and [`crate::Batch::final_obs`]'s positions). Nothing is
    /// added when any value is wrong.
    pub fn push_batch(&mut self, states: &[f32], actions: &[f32], next_states: &[f32]) -> Result<(), DatasetError> {
        let d = self.d;
        for (argument, x) in [("s", states), ("a", actions), ("s_next", next_states)] {
            if d == 0 || !x.len().is_multiple_of(d) || x.len() != states.len() {
                return Err(DatasetError::Transition {
                    argument,
                    problem: format!("length {} is not that of `s` ({}), a multiple of d = {d}", x.len(), states.len()),
                });
            }
            if let Some(i) = x.iter().position(|v| !v.is_finite()) {
                return Err(DatasetError::Transition { argument, problem: format!("element {i} is {}", x[i]) });
            }
        }
        self.states.extend_from_slice(states);
        self.actions.extend_from_slice(actions);
        self.next_states.extend_from_slice(next_states);
        Ok(())
    }

    /// Appends another dataset of the same dimension.
    pub fn extend(&mut self, other: &Self) -> Result<(), DatasetError> {
        if other.d != self.d {
            return Err(DatasetError::Transition {
                argument: "s",
                problem: format!("the other dataset is {}-dimensional, this one {}", other.d, self.d),
            });
        }
        self.push_batch(&other.states, &other.actions, &other.next_states)
    }

    /// The header line of a `d`-dimensional file.
    fn header(d: usize) -> String {
        let names = |f: &dyn Fn(usize) -> String| (0..d).map(f).collect::<Vec<_>>();
        [names(&|i| format!("s{i}")), names(&|i| format!("a{i}")), names(&|i| format!("s{i}_next"))].concat().join(",")
    }

    /// Writes the dataset in the file format of the module docs.
    pub fn write_csv(&self, mut w: impl Write) -> std::io::Result<()> {
        writeln!(w, "{}", Self::header(self.d))?;
        let mut line = String::new();
        for k in 0..self.len() {
            line.clear();
            let row = [&self.states, &self.actions, &self.next_states];
            for (j, x) in row.iter().flat_map(|v| &v[k * self.d..(k + 1) * self.d]).enumerate() {
                if j > 0 {
                    line.push(',');
                }
                write!(line, "{x}").expect("writing to a String");
            }
            writeln!(w, "{line}")?;
        }
        w.flush()
    }

    /// Reads a dataset in the file format of the module docs; `source_name` names
    /// it in errors.
    pub fn read_csv(r: impl BufRead, source_name: &str) -> Result<Self, DatasetError> {
        let bad =
            |line: usize, problem: String| DatasetError::Format { source_name: source_name.into(), line, problem };
        let io = |e: std::io::Error| DatasetError::Io { path: source_name.into(), source: e };
        let mut lines = r.lines();
        let header =
            lines.next().transpose().map_err(io)?.ok_or_else(|| bad(1, "empty file: no header line".into()))?;
        let columns: Vec<&str> = header.trim_end().split(',').collect();
        let d = columns.len() / 3;
        if d == 0 || columns.len() != 3 * d || header.trim_end() != Self::header(d) {
            return Err(bad(1, format!("the header must be `{}` (for d = 2), got `{header}`", Self::header(2))));
        }
        let names: Vec<String> = columns.iter().map(|c| (*c).to_owned()).collect();
        let mut data = Self::new(d);
        let mut row = vec![0.0_f32; 3 * d];
        for (i, line) in lines.enumerate() {
            let number = i + 2;
            let line = line.map_err(io)?;
            let line = line.trim_end();
            if line.is_empty() {
                continue;
            }
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != 3 * d {
                return Err(bad(number, format!("{} values, expected {} (the header's columns)", fields.len(), 3 * d)));
            }
            for ((x, f), name) in row.iter_mut().zip(&fields).zip(&names) {
                *x = f
                    .trim()
                    .parse::<f32>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| bad(number, format!("column {name}: expected a finite number, got `{f}`")))?;
            }
            data.push_batch(&row[..d], &row[d..2 * d], &row[2 * d..]).expect("checked above");
        }
        Ok(data)
    }

    /// Writes the dataset to `path`: to a temporary file beside it first, then
    /// renamed over it, so `path` is always either the old file or the whole new one.
    pub fn save(&self, path: &Path) -> Result<(), DatasetError> {
        let io = |e: std::io::Error| DatasetError::Io { path: path.to_path_buf(), source: e };
        let name = path.file_name().ok_or_else(|| io(std::io::Error::other("not a file name")))?;
        let tmp = path.with_file_name(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
        let result = (|| {
            let file = std::fs::File::create(&tmp)?;
            let mut w = std::io::BufWriter::new(file);
            self.write_csv(&mut w)?;
            w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
            std::fs::rename(&tmp, path)
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result.map_err(io)
    }

    /// Reads the dataset at `path`.
    pub fn load(path: &Path) -> Result<Self, DatasetError> {
        let file = std::fs::File::open(path).map_err(|e| DatasetError::Io { path: path.to_path_buf(), source: e })?;
        Self::read_csv(std::io::BufReader::new(file), &path.display().to_string())
    }
}
