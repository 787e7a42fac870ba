//! Typed errors of the library.

use std::path::PathBuf;

/// Every fallible operation of `shapecorr` returns this error.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened, read or written. The message is the operating system's;
    /// it is part of this error's text and not a separate source, so that a printed chain
    /// (`{:#}`) says it once.
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// A file was read but its content is malformed. `location` names the line or element.
    #[error("{path}: {location}: {message}")]
    Parse {
        path: PathBuf,
        location: String,
        message: String,
    },
    /// The mesh is valid as data but unsuitable for the requested operation.
    #[error("mesh unsuitable for {operation}: {message}")]
    Mesh {
        operation: &'static str,
        message: String,
    },
    /// A parameter is out of its valid range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// A numerical method failed (factorisation, non-convergence).
    #[error("numerical failure in {operation}: {message}")]
    Numerical {
        operation: &'static str,
        message: String,
    },
}

/// Shorthand for `Result<T, shapecorr::Error>`.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub(crate) fn parse(path: &std::path::Path, location: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Parse { path: path.to_path_buf(), location: location.into(), message: message.into() }
    }
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Error::Io { path: path.to_path_buf(), error: source }
    }
    pub(crate) fn mesh(operation: &'static str, message: impl Into<String>) -> Self {
        Error::Mesh { operation, message: message.into() }
    }
    pub(crate) fn numerical(operation: &'static str, message: impl Into<String>) -> Self {
        Error::Numerical { operation, message: message.into() }
    }
}
