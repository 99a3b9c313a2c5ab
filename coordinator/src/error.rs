//! The library's error: what decides the binary's exit code is a variant of its own
//! (configuration = 2, interrupted = 130), everything else is a message with the chain of causes
//! that led to it. [`Context`] adds a cause's context, as `anyhow` does, without the library
//! depending on `anyhow`.

use std::fmt::Display;

/// Exit code for configuration errors (bad file, bad value, unknown field).
pub const EXIT_CONFIG: i32 = 2;
/// Exit code of a run stopped by SIGINT/SIGTERM (128 + SIGINT).
pub const EXIT_INTERRUPTED: i32 = 130;

/// A boxed cause.
pub type Source = Box<dyn std::error::Error + Send + Sync + 'static>;

/// An error of the coordinator library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration file or value is bad.
    #[error(transparent)]
    Config(#[from] vfaug_protocol::ConfigError),
    /// The run was stopped by SIGINT/SIGTERM.
    #[error("interrupted by a termination signal")]
    Interrupted,
    /// A flag's value is out of what can be run (exit 2, as the argument parser's own usage errors).
    #[error("{0}")]
    Usage(String),
    /// An error of another library, as it is.
    #[error(transparent)]
    Source(Source),
    /// Anything else: a message, and what caused it.
    #[error("{msg}")]
    Other {
        /// What failed.
        msg: String,
        /// Why.
        #[source]
        source: Option<Source>,
    },
}

/// The library's result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An error with a message and no cause.
    pub fn msg(msg: impl Display) -> Self {
        Self::Other {
            msg: msg.to_string(),
            source: None,
        }
    }

    /// The first error of type `T` in this error's chain.
    pub fn find<T: std::error::Error + 'static>(&self) -> Option<&T> {
        let mut e: Option<&(dyn std::error::Error + 'static)> = Some(self);
        while let Some(x) = e {
            if let Some(t) = x.downcast_ref::<T>() {
                return Some(t);
            }
            if let Some(Error::Source(b)) = x.downcast_ref::<Error>()
                && let Some(t) = b.downcast_ref::<T>()
            {
                return Some(t);
            }
            e = x.source();
        }
        None
    }

    /// The process exit code this error asks for: 2 for configuration errors, 130
    /// when interrupted, else 1. Context added on top does not change it.
    pub fn exit_code(&self) -> i32 {
        let mut e: Option<&(dyn std::error::Error + 'static)> = Some(self);
        while let Some(x) = e {
            if x.is::<vfaug_protocol::ConfigError>() {
                return EXIT_CONFIG;
            }
            match x.downcast_ref::<Error>() {
                Some(Error::Config(_) | Error::Usage(_)) => return EXIT_CONFIG,
                Some(Error::Interrupted) => return EXIT_INTERRUPTED,
                _ => {}
            }
            e = x.source();
        }
        1
    }

    /// Whether the run was stopped by SIGINT/SIGTERM.
    pub fn is_interrupted(&self) -> bool {
        self.exit_code() == EXIT_INTERRUPTED
    }

    /// The message with its causes, `outer: inner: innermost`.
    pub fn chain(&self) -> String {
        let mut s = self.to_string();
        let mut e = std::error::Error::source(self);
        while let Some(x) = e {
            s.push_str(": ");
            s.push_str(&x.to_string());
            e = x.source();
        }
        s
    }
}

/// Foreign errors a `?` turns into [`Error::Source`].
macro_rules! from_source {
    ($($t:ty),* $(,)?) => {$(
        impl From<$t> for Error {
            fn from(e: $t) -> Self {
                Self::Source(Box::new(e))
            }
        }
    )*};
}

from_source!(
    std::io::Error,
    serde_json::Error,
    mcap::McapError,
    parquet::errors::ParquetError,
    arrow_schema::ArrowError,
    png::EncodingError,
    std::fmt::Error,
    std::num::ParseIntError,
    std::num::ParseFloatError,
    vfaug_protocol::episodes::EpisodeFileError,
    vfaug_policy::PolicyError,
    vfaug_worker::ipc::IpcError,
    vfaug_worker::job::JobError,
    std::string::FromUtf8Error,
    std::array::TryFromSliceError,
    plotters::drawing::DrawingAreaErrorKind<BitmapError>,
);

/// The error type of plotters' bitmap backend (PNG figures).
type BitmapError =
    <plotters::prelude::BitMapBackend<'static> as plotters::backend::DrawingBackend>::ErrorType;

/// Context on results and options: `.context("reading x")`, `.with_context(|| ..)`.
pub trait Context<T> {
    /// Wraps the error (or a `None`) in `ctx`.
    fn context<C: Display>(self, ctx: C) -> Result<T>;
    /// Wraps the error (or a `None`) in the context `f` makes, only when there is one.
    fn with_context<C: Display, F: FnOnce() -> C>(self, f: F) -> Result<T>;
}

impl<T, E: Into<Error>> Context<T> for std::result::Result<T, E> {
    fn context<C: Display>(self, ctx: C) -> Result<T> {
        self.map_err(|e| wrap(e.into(), ctx))
    }

    fn with_context<C: Display, F: FnOnce() -> C>(self, f: F) -> Result<T> {
        self.map_err(|e| wrap(e.into(), f()))
    }
}

impl<T> Context<T> for Option<T> {
    fn context<C: Display>(self, ctx: C) -> Result<T> {
        self.ok_or_else(|| Error::msg(ctx))
    }

    fn with_context<C: Display, F: FnOnce() -> C>(self, f: F) -> Result<T> {
        self.ok_or_else(|| Error::msg(f()))
    }
}

fn wrap(inner: Error, ctx: impl Display) -> Error {
    Error::Other {
        msg: ctx.to_string(),
        source: Some(Box::new(inner)),
    }
}

/// Returns early with an [`Error::Other`] made from a format string, or with an error value.
#[macro_export]
macro_rules! bail {
    ($msg:literal $(,)?) => { return Err($crate::Error::msg(format!($msg))) };
    ($fmt:literal, $($arg:tt)*) => { return Err($crate::Error::msg(format!($fmt, $($arg)*))) };
    ($err:expr $(,)?) => { return Err($crate::Error::from($err)) };
}

/// Returns [`Error::Usage`] (exit 2) with a formatted message unless the condition holds: a
/// flag's value that cannot be run, as the argument parser's own usage errors.
#[macro_export]
macro_rules! ensure_usage {
    ($cond:expr, $($arg:tt)*) => {
        if !$cond {
            return Err($crate::Error::Usage(format!($($arg)*)));
        }
    };
}

/// Returns [`Error::Usage`] (exit 2) with a formatted message.
#[macro_export]
macro_rules! bail_usage {
    ($($arg:tt)*) => { return Err($crate::Error::Usage(format!($($arg)*))) };
}

/// Returns early (as [`bail!`] does) unless the condition holds.
#[macro_export]
macro_rules! ensure {
    ($cond:expr, $($t:tt)*) => { if !$cond { $crate::bail!($($t)*); } };
}

/// An [`Error::Other`] made from a format string or from anything displayable.
#[macro_export]
macro_rules! err {
    ($msg:literal $(,)?) => { $crate::Error::msg(format!($msg)) };
    ($fmt:literal, $($arg:tt)*) => { $crate::Error::msg(format!($fmt, $($arg)*)) };
    ($e:expr $(,)?) => { $crate::Error::msg($e) };
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config_error() -> Error {
        let e = vfaug_protocol::Config::from_toml_str("[task]\nnope = 1\n", "c.toml")
            .expect_err("an unknown field");
        Error::from(e)
    }

    #[test]
    fn context_keeps_the_exit_code_of_the_cause() {
        let r: Result<()> = Err(config_error());
        let e = r.context("loading the job").expect_err("an error");
        assert_eq!(e.exit_code(), EXIT_CONFIG);
        assert!(e.chain().starts_with("loading the job: "), "{}", e.chain());
        let r: Result<()> = Err(Error::Interrupted);
        let e = r.with_context(|| "generating").expect_err("an error");
        assert_eq!(e.exit_code(), EXIT_INTERRUPTED);
        assert_eq!(e.chain(), "generating: interrupted by a termination signal");
    }

    #[test]
    fn foreign_errors_chain_their_messages() {
        let r: std::result::Result<(), std::io::Error> = Err(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            "no such file",
        ));
        let e = r.context("opening x.mcap").expect_err("an error");
        assert_eq!(e.exit_code(), 1);
        assert_eq!(e.chain(), "opening x.mcap: no such file");
        assert!(e.find::<std::io::Error>().is_some());
        let e: Error = err!("{} of {}", 1, 2);
        assert_eq!(e.chain(), "1 of 2");
    }
}
