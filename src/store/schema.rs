//! The run file's SQLite schema, its version stamp and the migration check run on every open.
//! A gonio run is recognised by `PRAGMA application_id` and versioned by `PRAGMA user_version`;
//! owns no run semantics (that is `store::RunStore`).

use std::path::Path;

use rusqlite::{Connection, ErrorCode};

use super::error::StoreError;

/// `PRAGMA application_id` of every gonio run file: the ASCII bytes "goni".
pub const APPLICATION_ID: i32 = 0x676F_6E69;

/// The schema version this build writes and reads (`PRAGMA user_version`).
pub const SCHEMA_VERSION: u32 = 3;

/// The columns of one measurement (nominal and measured pose, f and its standard error per
/// channel, flags) as SQL column definitions: a sample row and a sentinel row hold the same
/// measurement (`store::sentinels`), so both tables are written from this one list.
macro_rules! measurement_columns {
    () => {
        "theta_i_deg      REAL NOT NULL,
    phi_i_deg        REAL NOT NULL,
    theta_o_deg      REAL NOT NULL,
    phi_o_deg        REAL NOT NULL,
    theta_i_meas_deg REAL NOT NULL,
    phi_i_meas_deg   REAL NOT NULL,
    theta_o_meas_deg REAL NOT NULL,
    phi_o_meas_deg   REAL NOT NULL,
    brdf_r           REAL NOT NULL,
    brdf_g           REAL NOT NULL,
    brdf_b           REAL NOT NULL,
    std_r            REAL NOT NULL,
    std_g            REAL NOT NULL,
    std_b            REAL NOT NULL,
    flags            INTEGER NOT NULL CHECK (flags >= 0)"
    };
}
pub(super) use measurement_columns;

/// Schema version 1, created in one transaction by `RunStore::create`.
pub(super) const SCHEMA_V1: &str = concat!(
    "
CREATE TABLE run (
    id               INTEGER PRIMARY KEY CHECK (id = 1),
    gonio_version    TEXT NOT NULL,
    created_utc      TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%SZ', 'now')),
    material_label   TEXT NOT NULL,
    config_toml      TEXT NOT NULL,
    plan_json        TEXT NOT NULL,
    calibration_json TEXT,
    status           TEXT NOT NULL
) STRICT;
CREATE TABLE plan_poses (
    plan_index  INTEGER PRIMARY KEY CHECK (plan_index >= 0),
    pass        INTEGER NOT NULL,
    theta_i_deg REAL NOT NULL,
    phi_i_deg   REAL NOT NULL,
    theta_o_deg REAL NOT NULL,
    phi_o_deg   REAL NOT NULL
) STRICT;
CREATE TABLE samples (
    plan_index       INTEGER PRIMARY KEY CHECK (plan_index >= 0),
    ",
    measurement_columns!(),
    ",
    rig_time_s       REAL NOT NULL
) STRICT;
CREATE TABLE events (
    id        INTEGER PRIMARY KEY AUTOINCREMENT,
    time_utc  TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    kind      TEXT NOT NULL,
    message   TEXT NOT NULL,
    data_json TEXT NOT NULL
) STRICT;
"
);

/// Tables every current run file has.
const TABLES: [&str; 4] = ["run", "plan_poses", "samples", "events"];

/// Version 2: the uncertainty budget's components per sample (`Sample::budget`), 1/sr, one
/// column per component and channel (`u_<component>_<r|g|b>`). NULL = unknown: rows of a
/// version-1 file keep NULL there and read back with those components unknown.
const BUDGET_V2: &str = "
ALTER TABLE samples ADD COLUMN u_noise_r REAL;
ALTER TABLE samples ADD COLUMN u_noise_g REAL;
ALTER TABLE samples ADD COLUMN u_noise_b REAL;
ALTER TABLE samples ADD COLUMN u_dark_r REAL;
ALTER TABLE samples ADD COLUMN u_dark_g REAL;
ALTER TABLE samples ADD COLUMN u_dark_b REAL;
ALTER TABLE samples ADD COLUMN u_calibration_r REAL;
ALTER TABLE samples ADD COLUMN u_calibration_g REAL;
ALTER TABLE samples ADD COLUMN u_calibration_b REAL;
ALTER TABLE samples ADD COLUMN u_angle_r REAL;
ALTER TABLE samples ADD COLUMN u_angle_g REAL;
ALTER TABLE samples ADD COLUMN u_angle_b REAL;
ALTER TABLE samples ADD COLUMN u_patch_r REAL;
ALTER TABLE samples ADD COLUMN u_patch_g REAL;
ALTER TABLE samples ADD COLUMN u_patch_b REAL;
ALTER TABLE samples ADD COLUMN u_drift_r REAL;
ALTER TABLE samples ADD COLUMN u_drift_g REAL;
ALTER TABLE samples ADD COLUMN u_drift_b REAL;
";

/// Version 3: the budget's backlash component (`Budget::backlash`), kept apart from the angle
/// part as it is correlated across samples: three columns at the end, NULL (unknown) in rows
/// written before. The cells side table, where a file has one, gets them too
/// ([`BACKLASH_V3_CELLS`]).
const BACKLASH_V3: &str = "
ALTER TABLE samples ADD COLUMN u_backlash_r REAL;
ALTER TABLE samples ADD COLUMN u_backlash_g REAL;
ALTER TABLE samples ADD COLUMN u_backlash_b REAL;
";

/// [`BACKLASH_V3`] for the `cells` table (created with a run's first cells, so not in every
/// file).
const BACKLASH_V3_CELLS: &str = "
ALTER TABLE cells ADD COLUMN u_backlash_r REAL;
ALTER TABLE cells ADD COLUMN u_backlash_g REAL;
ALTER TABLE cells ADD COLUMN u_backlash_b REAL;
";

/// Migrations from older schema versions: `MIGRATIONS[k]` takes version `k + 1` to `k + 2`.
/// A new file is created as version 1 and then migrated in the same transaction; a schema
/// change appends its SQL here and bumps `SCHEMA_VERSION`.
pub(super) const MIGRATIONS: [&str; 2] = [BUDGET_V2, BACKLASH_V3];

/// Checks that `conn` is a gonio run file this build can read, upgrading an older schema in one
/// transaction. Errors: not SQLite / not gonio's / never finished creating → `NotAGonioRun`;
/// newer version → `NewerSchema`; a missing table → `Corrupt`.
pub(super) fn check_and_migrate(conn: &mut Connection, path: &Path) -> Result<(), StoreError> {
    let not_gonio = |reason: String| StoreError::NotAGonioRun { path: path.to_path_buf(), reason };
    let app_id: i32 = match conn.query_row("PRAGMA application_id", [], |r| r.get(0)) {
        Ok(id) => id,
        Err(e) if e.sqlite_error_code() == Some(ErrorCode::NotADatabase) => {
            return Err(not_gonio("not a SQLite database".into()))
        }
        Err(source) => return Err(sqlite(path, "reading the application id", source)),
    };
    if app_id != APPLICATION_ID {
        return Err(not_gonio(format!(
            "SQLite database with application_id {app_id:#010x}, gonio's is {APPLICATION_ID:#010x}"
        )));
    }
    let version = user_version(conn, path)?;
    if version == 0 {
        return Err(not_gonio("gonio's id but no schema: its creation never completed".into()));
    }
    if version > SCHEMA_VERSION {
        return Err(StoreError::NewerSchema {
            path: path.to_path_buf(),
            found: version,
            supported: SCHEMA_VERSION,
        });
    }
    if version < SCHEMA_VERSION {
        let tx = conn.transaction().map_err(|e| sqlite(path, "starting a migration", e))?;
        for sql in &MIGRATIONS[(version - 1) as usize..] {
            tx.execute_batch(sql).map_err(|e| sqlite(path, "migrating the schema", e))?;
        }
        let cells: i64 = tx
            .query_row(
                "SELECT count(*) FROM sqlite_schema WHERE type = 'table' AND name = 'cells'",
                [],
                |r| r.get(0),
            )
            .map_err(|e| sqlite(path, "listing tables", e))?;
        if version < 3 && cells == 1 {
            tx.execute_batch(BACKLASH_V3_CELLS)
                .map_err(|e| sqlite(path, "migrating the cells table", e))?;
        }
        tx.pragma_update(None, "user_version", SCHEMA_VERSION)
            .map_err(|e| sqlite(path, "stamping the schema version", e))?;
        tx.commit().map_err(|e| sqlite(path, "committing a migration", e))?;
    }
    for table in TABLES {
        let n: i64 = conn
            .query_row(
                "SELECT count(*) FROM sqlite_schema WHERE type = 'table' AND name = ?1",
                [table],
                |r| r.get(0),
            )
            .map_err(|e| sqlite(path, "listing tables", e))?;
        if n != 1 {
            return Err(StoreError::Corrupt {
                path: path.to_path_buf(),
                reason: format!("table `{table}` is missing"),
            });
        }
    }
    Ok(())
}

/// `PRAGMA user_version` of the open file.
pub(super) fn user_version(conn: &Connection, path: &Path) -> Result<u32, StoreError> {
    let v: i64 = conn
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .map_err(|e| sqlite(path, "reading the schema version", e))?;
    u32::try_from(v).map_err(|_| StoreError::Corrupt {
        path: path.to_path_buf(),
        reason: format!("negative schema version {v}"),
    })
}

/// Wraps a rusqlite error with the file and what was being done.
pub(super) fn sqlite(path: &Path, doing: &'static str, source: rusqlite::Error) -> StoreError {
    StoreError::Sqlite { path: path.to_path_buf(), doing, source }
}
