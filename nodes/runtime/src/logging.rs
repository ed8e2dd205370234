//! Logging: readable stderr lines in ROS's console format plus `/rosout` messages.
//!
//! Everything logged through the `log` crate by the suite's own crates (targets starting with
//! `lfgp`) goes to stderr at the chosen level and, once a node exists, to `/rosout`. Messages
//! from dependencies (the DDS stack) go to stderr only, and only when the node runs at `debug`
//! level: RustDDS reports routine events (loopback-only locators, shutdown order) as warnings
//! and errors, which would drown the node's own messages.

use crate::args::LogLevel;
use ros2_client::dds::{NodeLoggingHandle, RosoutRaw};
use std::io::Write as _;
use std::sync::{Mutex, OnceLock};
use std::time::{SystemTime, UNIX_EPOCH};

struct Logger {
    level: log::LevelFilter,
    foreign_level: log::LevelFilter,
    stderr: bool,
    rosout: Mutex<Option<(NodeLoggingHandle, String)>>,
}

static LOGGER: OnceLock<Logger> = OnceLock::new();

fn to_filter(level: LogLevel) -> log::LevelFilter {
    match level {
        LogLevel::Debug => log::LevelFilter::Debug,
        LogLevel::Info => log::LevelFilter::Info,
        LogLevel::Warn => log::LevelFilter::Warn,
        LogLevel::Error | LogLevel::Fatal => log::LevelFilter::Error,
    }
}

fn ours(target: &str) -> bool {
    target.starts_with("lfgp")
}

impl log::Log for Logger {
    fn enabled(&self, metadata: &log::Metadata<'_>) -> bool {
        let limit = if ours(metadata.target()) { self.level } else { self.foreign_level };
        metadata.level() <= limit
    }

    fn log(&self, record: &log::Record<'_>) {
        if !self.enabled(record.metadata()) {
            return;
        }
        let now = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
        let severity = match record.level() {
            log::Level::Error => "ERROR",
            log::Level::Warn => "WARN",
            log::Level::Info => "INFO",
            log::Level::Debug | log::Level::Trace => "DEBUG",
        };
        let rosout = self.rosout.lock().unwrap_or_else(|e| e.into_inner());
        let name = match (&*rosout, ours(record.target())) {
            (Some((_, logger_name)), true) => logger_name.clone(),
            _ => record.target().replace("::", "."),
        };
        if self.stderr {
            let line = format!("[{severity}] [{}.{:09}] [{name}]: {}\n", now.as_secs(), now.subsec_nanos(), record.args());
            crate::progress::around_bar(|| {
                let _ = std::io::stderr().lock().write_all(line.as_bytes());
            });
        }
        if let (Some((handle, logger_name)), true) = (&*rosout, ours(record.target())) {
            let level = match record.level() {
                log::Level::Error => ros2_client::ros2::LogLevel::Error,
                log::Level::Warn => ros2_client::ros2::LogLevel::Warn,
                log::Level::Info => ros2_client::ros2::LogLevel::Info,
                log::Level::Debug | log::Level::Trace => ros2_client::ros2::LogLevel::Debug,
            };
            let stamp = ros2_client::builtin_interfaces::Time::from_nanos(now.as_nanos() as i64);
            handle.rosout_raw(
                stamp,
                level,
                logger_name,
                &record.args().to_string(),
                record.file().unwrap_or(""),
                record.module_path().unwrap_or(""),
                record.line().unwrap_or(0),
            );
        }
    }

    fn flush(&self) {
        let _ = std::io::stderr().flush();
    }
}

/// Installs the process logger once; later calls keep the first configuration.
pub fn init(level: LogLevel, stderr: bool) {
    let level_filter = to_filter(level);
    let foreign = if level == LogLevel::Debug { log::LevelFilter::Debug } else { log::LevelFilter::Off };
    let logger = LOGGER.get_or_init(|| Logger { level: level_filter, foreign_level: foreign, stderr, rosout: Mutex::new(None) });
    if log::set_logger(logger).is_ok() {
        log::set_max_level(logger.level.max(logger.foreign_level));
    }
}

/// Sends the suite's log messages to `/rosout` through this node, under its logger name
/// (`ns.node`, as rcl names node loggers).
pub fn attach_rosout(handle: NodeLoggingHandle, logger_name: String) {
    if let Some(logger) = LOGGER.get() {
        *logger.rosout.lock().unwrap_or_else(|e| e.into_inner()) = Some((handle, logger_name));
    }
}
