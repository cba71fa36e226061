//! Errors and warnings of the mocap layer.
//!
//! A [`ParseError`] always says which file, which line (1-based; 0 when the
//! problem is not tied to one line) and what was expected. Problems a parser
//! can survive are [`Warning`]s returned next to the result.

use std::fmt;

/// What went wrong while reading a motion or skeleton file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The file ended before something it promised.
    #[error("unexpected end of file: expected {expected}")]
    UnexpectedEof {
        /// What the parser was looking for.
        expected: String,
    },
    /// A token or line other than the expected one.
    #[error("expected {expected}, found {found}")]
    Expected {
        /// What the parser was looking for.
        expected: String,
        /// What it found instead (quoted token or a description).
        found: String,
    },
    /// A number could not be read.
    #[error("expected {expected}, found \"{token}\"")]
    InvalidNumber {
        /// The offending token.
        token: String,
        /// What kind of number was expected.
        expected: &'static str,
    },
    /// NaN or infinity where a finite number is needed.
    #[error("value \"{token}\" is not a finite number")]
    NonFinite {
        /// The offending token.
        token: String,
    },
    /// A bone or joint name the skeleton does not define.
    #[error("unknown bone \"{name}\"")]
    UnknownBone {
        /// The name as written.
        name: String,
    },
    /// A bone or joint defined (or given values) twice.
    #[error("bone \"{name}\" appears twice")]
    DuplicateBone {
        /// The name as written.
        name: String,
    },
    /// A bone line with the wrong number of values.
    #[error("bone \"{bone}\" has {found} values, expected {expected}")]
    WrongValueCount {
        /// The bone.
        bone: String,
        /// Its number of channels.
        expected: usize,
        /// How many values the line holds.
        found: usize,
    },
    /// A frame that lacks some of the skeleton's animated bones.
    #[error("frame {frame} lacks values for {missing}")]
    IncompleteFrame {
        /// The frame number as written in the file.
        frame: i64,
        /// The missing bones, comma separated.
        missing: String,
    },
    /// The hierarchy is not a tree rooted at the root.
    #[error("hierarchy: {message}")]
    Hierarchy {
        /// What is wrong, naming the bones involved.
        message: String,
    },
    /// A size beyond what relmo accepts (guards against absurd inputs).
    #[error("{what} is {value}, more than the limit of {limit}")]
    TooLarge {
        /// What was counted.
        what: &'static str,
        /// The count found.
        value: u64,
        /// The accepted maximum.
        limit: u64,
    },
    /// A size or rate beyond a configured limit ([`super::Limits`]); nothing
    /// was allocated for it.
    #[error("{message}")]
    Limit {
        /// The limit's config key, e.g. `limits.max_fps`.
        limit: &'static str,
        /// What was found and the limit, e.g. `frame time 1e-300 s is
        /// 1e300 Hz, above limits.max_fps = 2000`.
        message: String,
    },
    /// A binary file (C3D) that is not what it should be at a byte offset.
    #[error("byte {offset}: expected {expected}, found {found}")]
    AtByte {
        /// Offset from the start of the file, 0-based.
        offset: u64,
        /// What the reader was looking for.
        expected: String,
        /// What it found instead.
        found: String,
    },
    /// Anything else, described in words.
    #[error("{0}")]
    Invalid(String),
}

impl ErrorKind {
    /// The config key of the limit this error is about (`limits.max_fps`,
    /// …), or `None` when it is not a [`ErrorKind::Limit`].
    pub fn limit_key(&self) -> Option<&'static str> {
        match self {
            ErrorKind::Limit { limit, .. } => Some(limit),
            _ => None,
        }
    }
}

/// A parse error: file, line and what was expected.
#[derive(Debug, Clone, PartialEq)]
pub struct ParseError {
    /// File name (or other display name) of the input.
    pub file: String,
    /// 1-based line number; 0 when not tied to a line.
    pub line: usize,
    /// What went wrong.
    pub kind: ErrorKind,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "{}:{}: {}", self.file, self.line, self.kind)
        } else {
            write!(f, "{}: {}", self.file, self.kind)
        }
    }
}

impl std::error::Error for ParseError {}

/// A problem a parser survived, reported next to its result.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Warning {
    /// File name of the input.
    pub file: String,
    /// 1-based line; 0 when not tied to a line.
    pub line: usize,
    /// What happened and what relmo did about it.
    pub message: String,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "{}:{}: warning: {}", self.file, self.line, self.message)
        } else {
            write!(f, "{}: warning: {}", self.file, self.message)
        }
    }
}

/// Any error of the mocap layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be parsed.
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// The skeleton lacks standard joints the features need.
    #[error("{file}: skeleton lacks the standard joints {missing} (joint map \"{map}\")")]
    MissingJoints {
        /// The skeleton's file.
        file: String,
        /// The joint map that was tried.
        map: String,
        /// The missing standard names, comma separated.
        missing: String,
    },
    /// A C3D file lacks markers its marker map needs (`maps`: each map
    /// tried, with the markers it lacks).
    #[error("{file}: {}", missing_markers_message(maps, *guessed))]
    MissingMarkers {
        /// The C3D file.
        file: String,
        /// Each marker map tried and the markers of it the file lacks.
        maps: Vec<(String, Vec<String>)>,
        /// The maps were the built-in ones, tried because no map was given.
        guessed: bool,
    },
    /// An AMC motion was given without its ASF skeleton.
    #[error("{file}: an AMC motion needs its ASF skeleton, and none was given (upload: a `skeleton` file part or a stored `skeleton_id`; command line: --skeleton FILE.asf)")]
    MissingSkeleton {
        /// The AMC file.
        file: String,
    },
    /// The file's format is not recognised or does not fit its role.
    #[error("{file}: {message}")]
    Format {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// A joint map file is malformed.
    #[error("{file}: joint map: {message}")]
    JointMap {
        /// The joint map file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// Reading a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
}

fn missing_markers_message(maps: &[(String, Vec<String>)], guessed: bool) -> String {
    let each: Vec<String> = maps
        .iter()
        .map(|(m, l)| format!("{m} lacks {}", l.join(" ")))
        .collect();
    if guessed {
        format!(
            "no built-in marker map fits the file's markers ({}); give a marker map \
             (--marker-map, or an upload's `marker_map` field)",
            each.join("; ")
        )
    } else {
        format!(
            "the file lacks markers of its marker map: {}",
            each.join("; ")
        )
    }
}

impl Error {
    /// The config key of the limit a file exceeded (`limits.max_fps`, …), for
    /// a `limit_exceeded` answer with `details.limit`; `None` for any other error.
    pub fn limit_key(&self) -> Option<&'static str> {
        match self {
            Error::Parse(p) => p.kind.limit_key(),
            _ => None,
        }
    }
}

/// Builds [`ParseError`]s for one file.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ctx<'a> {
    pub file: &'a str,
}

impl Ctx<'_> {
    pub fn err(&self, line: usize, kind: ErrorKind) -> ParseError {
        ParseError {
            file: self.file.to_string(),
            line,
            kind,
        }
    }

    pub fn invalid(&self, line: usize, message: impl Into<String>) -> ParseError {
        self.err(line, ErrorKind::Invalid(message.into()))
    }

    pub fn expected(
        &self,
        line: usize,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> ParseError {
        self.err(
            line,
            ErrorKind::Expected {
                expected: expected.into(),
                found: found.into(),
            },
        )
    }

    pub fn eof(&self, line: usize, expected: impl Into<String>) -> ParseError {
        self.err(
            line,
            ErrorKind::UnexpectedEof {
                expected: expected.into(),
            },
        )
    }

    pub fn warning(&self, line: usize, message: impl Into<String>) -> Warning {
        Warning {
            file: self.file.to_string(),
            line,
            message: message.into(),
        }
    }
}
