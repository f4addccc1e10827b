//! Errors raised while loading a scene: every one names the file and the line or key.

use std::path::PathBuf;

/// A scene could not be loaded. The `Display` form names the file and the line or key.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The TOML scene description is malformed or has an unknown or invalid key.
    #[error("{path}: {message}")]
    Toml { path: PathBuf, message: String },
    /// A line of an OBJ or MTL file is malformed or holds an invalid value.
    #[error("{path}:{line}: {message}")]
    Line { path: PathBuf, line: usize, message: String },
    /// A value in the scene is invalid (the message names the key or material).
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

impl SceneError {
    pub(crate) fn line(path: &std::path::Path, line: usize, message: impl Into<String>) -> Self {
        SceneError::Line { path: path.to_path_buf(), line, message: message.into() }
    }

    pub(crate) fn invalid(path: &std::path::Path, message: impl Into<String>) -> Self {
        SceneError::Invalid { path: path.to_path_buf(), message: message.into() }
    }
}
