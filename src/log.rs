//! Logging. Every line the commands print about what happens comes from `tracing`, with a
//! timestamp: `--log-format human` (the default: time, level, a sentence) or `json` (one
//! object a line: `timestamp`, `level`, `event` — the event's machine name, e.g.
//! `worker.joined` — its fields, and `message`). Tools and tests read the JSON fields, never
//! the sentences. While a progress bar is drawn on the terminal, lines print above it.

use std::io::Write;
use std::sync::Mutex;

use clap::ValueEnum;
use indicatif::ProgressBar;
use tracing_subscriber::fmt::format::debug_fn;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// Time, level and a sentence for a person.
    #[default]
    Human,
    /// One JSON object a line, with every field of the event.
    Json,
}

/// The progress bar being drawn, if any: log lines are printed above it.
static BAR: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// Draw log lines above `bar` until [`clear_bar`].
pub fn set_bar(bar: &ProgressBar) {
    *BAR.lock().expect("bar lock") = Some(bar.clone());
}

pub fn clear_bar() {
    *BAR.lock().expect("bar lock") = None;
}

/// Standard error, printing above the progress bar while one is drawn.
struct AboveTheBar;

impl Write for AboveTheBar {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let bar = BAR.lock().expect("bar lock").clone();
        match bar {
            Some(bar) if !bar.is_hidden() => bar.suspend(|| std::io::stderr().write_all(buf))?,
            _ => std::io::stderr().write_all(buf)?,
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

/// Install the subscriber for `format` (once, at start).
pub fn init(format: LogFormat) {
    let builder = tracing_subscriber::fmt()
        .with_writer(|| AboveTheBar)
        .with_target(false);
    let _ = match format {
        LogFormat::Human => builder
            .with_ansi(false)
            // The sentence only: the fields are for the JSON format.
            .fmt_fields(debug_fn(|w, field, value| {
                if field.name() == "message" {
                    write!(w, "{value:?}")
                } else {
                    Ok(())
                }
            }))
            .try_init(),
        LogFormat::Json => builder
            .json()
            .flatten_event(true)
            .with_current_span(false)
            .with_span_list(false)
            .try_init(),
    };
}

/// Log `$message` (a format string and its arguments) at the severity `$warn` says, with the
/// machine name `event = $kind` and the fields given.
macro_rules! emit {
    ($warn:expr, $kind:expr, { $($field:tt)* }, $($message:tt)+) => {
        if $warn {
            tracing::warn!(event = $kind, $($field)* $($message)+)
        } else {
            tracing::info!(event = $kind, $($field)* $($message)+)
        }
    };
}
pub(crate) use emit;

/// A tessera process's stderr read as JSON events (it was started with `--log-format json`):
/// each line that is an event, as its fields.
pub fn json_events(stderr: impl std::io::Read) -> impl Iterator<Item = serde_json::Value> {
    std::io::BufRead::lines(std::io::BufReader::new(stderr))
        .map_while(Result::ok)
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(&l).ok())
        .filter(|v| v.get("event").is_some())
}
