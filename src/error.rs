//! The crate's error type: every fallible library call returns [`Result`].

use std::fmt;
use std::path::PathBuf;

/// Everything that can go wrong in the library, with enough context to find the cause.
#[derive(Debug)]
#[non_exhaustive]
pub enum Error {
    /// A configuration or hyperparameter is outside its valid range.
    InvalidConfig {
        /// The field, e.g. `"adam.lr"`.
        field: String,
        /// What was wrong and what is expected.
        reason: String,
    },
    /// Input data is malformed (wrong shape, non-finite, out of range...).
    InvalidInput {
        /// Where the problem is (method, row, member, file and line...).
        location: String,
        /// What was wrong and what is expected.
        reason: String,
    },
    /// Two shapes that must agree do not.
    Shape {
        /// What was being matched.
        context: String,
        /// The expected shape or size.
        expected: String,
        /// The shape or size found.
        found: String,
    },
    /// A numeric computation produced a NaN or an infinity.
    NonFinite {
        /// Where it happened.
        context: String,
    },
    /// Reading or writing a file failed.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A program ssw was asked to run (a policy command) could not be started.
    ProgramStart {
        /// The program, as given.
        program: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A document could not be parsed.
    Parse {
        /// The file (or `<stdin>`).
        path: String,
        /// Where in the document, e.g. `line 3, column 7` or `field "c"`.
        location: String,
        /// What was wrong.
        reason: String,
    },
    /// The run was stopped before it finished (Ctrl-C in a front end); what it wrote is
    /// kept, and the same run again resumes.
    Interrupted {
        /// Where it stopped.
        at: String,
    },
}

impl Error {
    /// Shorthand for [`Error::InvalidConfig`].
    pub fn config(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidConfig {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// Shorthand for [`Error::InvalidInput`].
    pub fn input(location: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidInput {
            location: location.into(),
            reason: reason.into(),
        }
    }

    /// Shorthand for [`Error::Shape`].
    pub fn shape(
        context: impl Into<String>,
        expected: impl fmt::Display,
        found: impl fmt::Display,
    ) -> Self {
        Error::Shape {
            context: context.into(),
            expected: expected.to_string(),
            found: found.to_string(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidConfig { field, reason } => {
                write!(f, "invalid configuration `{field}`: {reason}")
            }
            Error::InvalidInput { location, reason } => write!(f, "{location}: {reason}"),
            Error::Shape {
                context,
                expected,
                found,
            } => write!(f, "{context}: expected {expected}, found {found}"),
            Error::NonFinite { context } => write!(f, "non-finite value: {context}"),
            Error::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Error::ProgramStart { program, source } => {
                write!(f, "cannot start the program {program:?}: {source}")
            }
            Error::Parse {
                path,
                location,
                reason,
            } => write!(f, "{path}: {location}: {reason}"),
            Error::Interrupted { at } => write!(
                f,
                "interrupted at {at}: what was written is kept, and the same run again \
                 resumes"
            ),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Io { source, .. } | Error::ProgramStart { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
