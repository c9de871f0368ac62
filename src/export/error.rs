//! `ExportError`: what can go wrong writing a run out (store, file, format), naming the file.
//! Owns only the error type.

use std::path::PathBuf;

use crate::store::{FileError, StoreError};

/// An error of `export`.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Reading the run failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// Writing an output file failed.
    #[error(transparent)]
    Io(FileError),
    /// The CSV writer failed.
    #[error("writing CSV: {0}")]
    Csv(#[from] csv::Error),
    /// The run has nothing to put in the requested output.
    #[error("{path}: {reason}")]
    Empty { path: PathBuf, reason: String },
    /// Writing the MERL table failed inside gonio-brdf.
    #[error("{path}: writing the MERL table: {reason}")]
    Merl { path: PathBuf, reason: String },
    /// Building a renderer/exchange file failed.
    #[error("{path}: writing the {format} file: {reason}")]
    Format { path: PathBuf, format: &'static str, reason: String },
}

impl ExportError {
    pub(crate) fn io(path: &std::path::Path, doing: &'static str, source: std::io::Error) -> Self {
        ExportError::Io(FileError { path: path.to_path_buf(), doing, source })
    }
}
