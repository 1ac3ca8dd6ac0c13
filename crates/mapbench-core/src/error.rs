//! The one error type of the kernels; the bindings map it to Python exceptions in one place.

use std::fmt;

/// What went wrong in a kernel.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An argument is out of its valid range or inconsistent with another (the message says which).
    InvalidArgument(String),
    /// A requested grid has more cells than allowed or than memory can address.
    TooLarge(String),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidArgument(msg) | Error::TooLarge(msg) => f.write_str(msg),
        }
    }
}

impl std::error::Error for Error {}

/// Result type of the kernels.
pub type Result<T> = std::result::Result<T, Error>;
