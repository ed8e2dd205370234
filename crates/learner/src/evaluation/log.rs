//! The evaluation CSV, `eval.csv`: one row per task and evaluation, appended as a run goes on and
//! read back when it resumes or is plotted.

use super::{CSV_HEADER, EvalError, io_error};
use lfgp_sim::Task;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// One line of `eval.csv`: the evaluation of one task after `env_steps` environment steps.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalRow {
    /// Environment steps of training when the actor was evaluated.
    pub env_steps: u64,
    /// Learner updates at that time.
    pub updates: u64,
    /// `lfgp`, `dac`, `bc`, `multitask_bc`, ... (no commas, quotes or line breaks).
    pub method: String,
    /// The evaluated task.
    pub task: Task,
    /// Fraction of successful episodes.
    pub success_rate: f64,
    /// Mean hand-crafted return.
    pub mean_return: f64,
    /// Mean step of success over the successful episodes (empty in the CSV without any).
    pub mean_success_step: Option<f64>,
    /// Episodes run.
    pub episodes: u32,
}

impl EvalRow {
    /// The row's fields in the order of [`CSV_HEADER`]; floats in Rust's shortest round-trip
    /// form, an empty field for a missing success step.
    fn fields(&self) -> [String; 8] {
        [
            self.env_steps.to_string(),
            self.updates.to_string(),
            self.method.clone(),
            self.task.to_string(),
            self.success_rate.to_string(),
            self.mean_return.to_string(),
            self.mean_success_step.map(|s| s.to_string()).unwrap_or_default(),
            self.episodes.to_string(),
        ]
    }

    /// The row as a CSV line (no line break).
    pub fn to_csv_line(&self) -> String {
        let mut writer = csv::WriterBuilder::new().terminator(csv::Terminator::Any(b'\n')).from_writer(Vec::new());
        // Writing into memory cannot fail; the method has no characters that need quoting.
        let _ = writer.write_record(self.fields());
        let bytes = writer.into_inner().unwrap_or_default();
        String::from_utf8_lossy(&bytes).trim_end_matches('\n').to_string()
    }

    /// Parses a line written by [`EvalRow::to_csv_line`].
    pub fn from_csv_line(line: &str) -> Result<EvalRow, String> {
        let mut reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).from_reader(line.as_bytes());
        match reader.records().next() {
            Some(Ok(record)) => EvalRow::from_record(&record),
            Some(Err(e)) => Err(e.to_string()),
            None => Err("an empty line".into()),
        }
    }

    fn from_record(fields: &csv::StringRecord) -> Result<EvalRow, String> {
        let fields: Vec<&str> = fields.iter().collect();
        let [env_steps, updates, method, task, success_rate, mean_return, mean_success_step, episodes] = fields[..] else {
            return Err(format!("{} fields, expected 8 ({CSV_HEADER})", fields.len()));
        };
        let number = |name: &str, text: &str| -> Result<f64, String> {
            let v: f64 = text.trim().parse().map_err(|_| format!("{name} {text:?} is not a number"))?;
            if v.is_finite() { Ok(v) } else { Err(format!("{name} {text:?} is not finite")) }
        };
        let count = |name: &str, text: &str| -> Result<u64, String> {
            text.trim().parse().map_err(|_| format!("{name} {text:?} is not a whole number"))
        };
        let success_rate = number("success_rate", success_rate)?;
        if !(0.0..=1.0).contains(&success_rate) {
            return Err(format!("success_rate {success_rate} is outside [0, 1]"));
        }
        let row = EvalRow {
            env_steps: count("env_steps", env_steps)?,
            updates: count("updates", updates)?,
            method: method.trim().to_string(),
            task: Task::from_name(task.trim()).ok_or_else(|| format!("unknown task {task:?}"))?,
            success_rate,
            mean_return: number("mean_return", mean_return)?,
            mean_success_step: if mean_success_step.trim().is_empty() {
                None
            } else {
                Some(number("mean_success_step", mean_success_step)?)
            },
            episodes: u32::try_from(count("episodes", episodes)?).map_err(|_| format!("episodes {episodes} is too large"))?,
        };
        check_method(&row.method)?;
        Ok(row)
    }
}

fn check_method(method: &str) -> Result<(), String> {
    if method.is_empty() || method.contains([',', '"', '\n', '\r']) {
        Err(format!("method {method:?} must be non-empty, without commas, quotes or line breaks"))
    } else {
        Ok(())
    }
}

/// Parses the text of an evaluation CSV (`path` only names the file in errors). An empty text
/// has no rows; otherwise the first line must be [`CSV_HEADER`]. Blank lines are skipped.
pub fn parse_csv(text: &str, path: &Path) -> Result<Vec<EvalRow>, EvalError> {
    let csv = |line: u64, message: String| EvalError::Csv { path: path.to_path_buf(), line: line as usize, message };
    let line_of = |record: &csv::StringRecord| record.position().map_or(0, |p| p.line());
    let mut reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).from_reader(text.as_bytes());
    let mut records = reader.records().filter(|r| !matches!(r, Ok(record) if record.iter().all(|f| f.trim().is_empty())));
    match records.next() {
        None => return Ok(Vec::new()),
        Some(Err(e)) => return Err(csv(e.position().map_or(0, |p| p.line()), e.to_string())),
        Some(Ok(header)) => {
            let text = header.iter().collect::<Vec<_>>().join(",");
            if text.trim() != CSV_HEADER {
                return Err(csv(line_of(&header), format!("header {text:?}, expected {CSV_HEADER:?}")));
            }
        }
    }
    records
        .map(|record| match record {
            Ok(record) => EvalRow::from_record(&record).map_err(|m| csv(line_of(&record), m)),
            Err(e) => Err(csv(e.position().map_or(0, |p| p.line()), e.to_string())),
        })
        .collect()
}

/// Reads an evaluation CSV file.
pub fn read_csv(path: &Path) -> Result<Vec<EvalRow>, EvalError> {
    let text = std::fs::read_to_string(path).map_err(io_error(path))?;
    parse_csv(&text, path)
}

/// An `eval.csv` that evaluations are appended to: the header once, then one row per task and
/// evaluation. Opening reads back what an earlier run wrote.
#[derive(Debug, Clone)]
pub struct EvalLog {
    path: PathBuf,
    rows: Vec<EvalRow>,
}

impl EvalLog {
    /// Opens `path`, reading its rows if it exists (a missing file is created on the first
    /// [`EvalLog::append`]); a file that is not an evaluation CSV is an error.
    pub fn open(path: &Path) -> Result<EvalLog, EvalError> {
        let rows = if path.exists() { read_csv(path)? } else { Vec::new() };
        Ok(EvalLog { path: path.to_path_buf(), rows })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every row: those read at opening, then those appended.
    pub fn rows(&self) -> &[EvalRow] {
        &self.rows
    }

    /// Appends `rows` to the file (writing the header first into a new or empty file).
    pub fn append(&mut self, rows: &[EvalRow]) -> Result<(), EvalError> {
        for row in rows {
            check_method(&row.method).map_err(EvalError::Config)?;
        }
        let existing = match std::fs::read(&self.path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(source) => return Err(EvalError::Io { path: self.path.clone(), source }),
        };
        let mut text = String::new();
        if existing.iter().all(u8::is_ascii_whitespace) {
            text += CSV_HEADER;
            text.push('\n');
        } else if existing.last() != Some(&b'\n') {
            text.push('\n'); // a file cut off after its last row: do not glue the next one to it
        }
        for row in rows {
            text += &row.to_csv_line();
            text.push('\n');
        }
        let mut file = std::fs::OpenOptions::new().create(true).append(true).open(&self.path).map_err(io_error(&self.path))?;
        if existing.iter().all(u8::is_ascii_whitespace) {
            file.set_len(0).map_err(io_error(&self.path))?;
        }
        file.write_all(text.as_bytes()).and_then(|()| file.flush()).map_err(io_error(&self.path))?;
        self.rows.extend_from_slice(rows);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::{CSV_FILE, EvalResult, TaskEval};

    fn sample_rows() -> Vec<EvalRow> {
        let result = EvalResult {
            main_task: Task::Stack,
            episodes_per_task: 50,
            episode_steps: 360,
            seed: 0,
            tasks: vec![
                TaskEval {
                    task: Task::Stack,
                    head: 2,
                    success_rate: 0.34,
                    mean_return: 123.456789,
                    mean_success_step: Some(201.5),
                    latched_rates: vec![],
                    episodes: vec![],
                },
                TaskEval {
                    task: Task::Reach,
                    head: 4,
                    success_rate: 0.0,
                    mean_return: -0.1,
                    mean_success_step: None,
                    latched_rates: vec![],
                    episodes: vec![],
                },
            ],
        };
        let mut rows = result.rows(100_000, 90_000, "lfgp");
        rows.extend(result.rows(200_000, 190_000, "lfgp").into_iter().map(|r| EvalRow { success_rate: 0.5, ..r }));
        rows
    }

    #[test]
    fn csv_round_trips_and_appends() {
        let dir_scratch = lfgp_test_support::scratch("eval-csv");
        let dir = dir_scratch.path().to_path_buf();
        let path = dir.join(CSV_FILE);
        let _ = std::fs::remove_file(&path);
        let rows = sample_rows();
        let mut log = EvalLog::open(&path).unwrap();
        assert!(log.rows().is_empty());
        log.append(&rows[..2]).unwrap();
        let mut reopened = EvalLog::open(&path).unwrap();
        assert_eq!(reopened.rows(), &rows[..2]);
        reopened.append(&rows[2..]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.matches(CSV_HEADER).count(), 1, "{text}");
        assert_eq!(text.lines().count(), 5);
        assert!(text.contains("\n100000,90000,lfgp,reach,0,-0.1,,0\n"), "{text}");
        assert_eq!(read_csv(&path).unwrap(), rows);
        assert_eq!(EvalLog::open(&path).unwrap().rows(), rows.as_slice());
        // A file cut after its last row still takes new rows on their own lines.
        std::fs::write(&path, text.trim_end()).unwrap();
        EvalLog::open(&path).unwrap().append(&rows[..1]).unwrap();
        assert_eq!(read_csv(&path).unwrap().len(), 5);
    }

    #[test]
    fn malformed_csv_is_refused_with_its_line() {
        let path = Path::new("eval.csv");
        let good = format!("{CSV_HEADER}\n{}\n", sample_rows()[0].to_csv_line());
        assert_eq!(parse_csv(&good, path).unwrap().len(), 1);
        assert!(parse_csv("", path).unwrap().is_empty());
        let err = |text: &str| parse_csv(text, path).unwrap_err().to_string();
        assert!(err("step,task\n").contains("eval.csv:1: header"), "{}", err("step,task\n"));
        assert!(err(&format!("{good}1,2,lfgp,stack\n")).contains("eval.csv:3: 4 fields"));
        assert!(err(&format!("{good}1,2,lfgp,flip,0.5,1,,50\n")).contains("unknown task"));
        assert!(err(&format!("{good}1,2,lfgp,stack,1.5,1,,50\n")).contains("outside [0, 1]"));
        assert!(err(&format!("{good}x,2,lfgp,stack,0.5,1,,50\n")).contains("env_steps"));
        assert!(err(&format!("{good}1,2,lfgp,stack,0.5,NaN,,50\n")).contains("not finite"));
        let mut log = EvalLog { path: std::env::temp_dir().join("never-written.csv"), rows: vec![] };
        let bad = EvalRow { method: "a,b".into(), ..sample_rows()[0].clone() };
        assert!(log.append(&[bad]).unwrap_err().to_string().contains("commas"));
    }
}
