//! SQLite persistence: saved terrains and episode runs, each write in a transaction.
//!
//! The file is opened in WAL mode with `synchronous = FULL`, so a committed write survives a crash
//! of the process (and of the machine). On opening, episodes left `queued` or `running` by a
//! server that stopped are marked `interrupted`.

use std::path::Path;
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use lgrhp_terrain::file::TerrainFile;
use rusqlite::{params, Connection, OptionalExtension};
use serde::Serialize;

use crate::error::ApiError;

/// The `meta` key of the demo terrains' ids (comma-separated), written when they are seeded
/// (a database seeded before it existed has no demo flags).
const DEMO_IDS_KEY: &str = "demo_terrain_ids";

/// Version of the schema (the `user_version` pragma).
pub const SCHEMA_VERSION: i64 = 1;

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS terrains (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    patches INTEGER NOT NULL,
    body TEXT NOT NULL,
    created_at INTEGER NOT NULL,
    updated_at INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS episodes (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    status TEXT NOT NULL,
    terrain_id INTEGER,
    terrain_name TEXT NOT NULL,
    method TEXT NOT NULL,
    config TEXT NOT NULL,
    cycles_requested INTEGER NOT NULL,
    cycles_done INTEGER NOT NULL DEFAULT 0,
    summary TEXT,
    record TEXT,
    error TEXT,
    created_at INTEGER NOT NULL,
    updated_at INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
";

/// Seconds since the Unix epoch.
pub fn now() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64)
}

fn db_err(e: rusqlite::Error) -> ApiError {
    ApiError::internal(format!("database: {e}"))
}

/// A saved terrain in a list.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TerrainSummary {
    pub id: i64,
    pub name: String,
    pub patches: usize,
    pub created_at: i64,
    pub updated_at: i64,
    /// One of the demo terrains the database was seeded with (the UI asks before overwriting).
    pub demo: bool,
}

/// Longest terrain name (characters).
pub const MAX_NAME_CHARS: usize = 80;

/// A terrain's name: 1..=[`MAX_NAME_CHARS`] characters, no control characters.
pub fn check_name(name: &str) -> Result<(), ApiError> {
    let n = name.chars().count();
    if name.trim().is_empty() {
        return Err(ApiError::bad_request(
            "name: empty: give the terrain a name",
        ));
    }
    if n > MAX_NAME_CHARS {
        return Err(ApiError::bad_request(format!(
            "name: {n} characters exceed this server's limit of {MAX_NAME_CHARS}"
        )));
    }
    if name.chars().any(char::is_control) {
        return Err(ApiError::bad_request(
            "name: control characters (newlines, tabs, ...) are not allowed",
        ));
    }
    Ok(())
}

/// 400 if another terrain than `except` has this name (checked in the write's transaction).
fn unique_name(tx: &rusqlite::Transaction<'_>, name: &str, except: i64) -> Result<(), ApiError> {
    let other: Option<i64> = tx
        .query_row(
            "SELECT id FROM terrains WHERE name = ?1 AND id != ?2 ORDER BY id LIMIT 1",
            params![name, except],
            |r| r.get(0),
        )
        .optional()
        .map_err(db_err)?;
    match other {
        Some(id) => Err(ApiError::bad_request(format!(
            "name: a terrain named `{name}` exists already (id {id}); choose another name"
        ))),
        None => Ok(()),
    }
}

/// A stored episode run.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRow {
    pub id: i64,
    pub status: String,
    pub terrain_id: Option<i64>,
    pub terrain_name: String,
    pub method: String,
    /// The episode configuration (JSON text).
    pub config: String,
    pub cycles_requested: usize,
    pub cycles_done: usize,
    /// The summary and the record (JSON text), once the run ended.
    pub summary: Option<String>,
    pub record: Option<String>,
    pub error: Option<String>,
    pub created_at: i64,
    pub updated_at: i64,
}

/// What a new episode row holds.
pub struct NewEpisode<'a> {
    pub terrain_id: Option<i64>,
    pub terrain_name: &'a str,
    pub method: &'a str,
    pub config: &'a str,
    pub cycles_requested: usize,
}

/// The database: one connection behind a mutex (every statement is short).
pub struct Db {
    conn: Mutex<Connection>,
    /// The database file, open with an exclusive advisory lock while this `Db` lives: a second
    /// server on the same file refuses to start.
    _lock: Option<std::fs::File>,
}

/// Takes an exclusive advisory lock (`flock`) on the file at `path` (created if missing).
fn lock_file(path: &Path) -> Result<std::fs::File, String> {
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| format!("cannot open the database {}: {e}", path.display()))?;
    #[cfg(unix)]
    {
        use rustix::fs::{flock, FlockOperation};
        match flock(&f, FlockOperation::NonBlockingLockExclusive) {
            Ok(()) => {}
            Err(rustix::io::Errno::WOULDBLOCK) => {
                return Err(format!(
                    "the database {} is in use by another lgrhp server (it holds the file's lock): stop that server or give another --db",
                    path.display()
                ))
            }
            Err(e) => return Err(format!("cannot lock the database {}: {e}", path.display())),
        }
    }
    Ok(f)
}

impl Db {
    /// Opens (or creates) the database at `path` (`:memory:` for a private in-memory one),
    /// creates the schema and marks interrupted runs. Returns the number of runs marked.
    pub fn open(path: &Path) -> Result<(Db, usize), String> {
        let memory = path.as_os_str() == ":memory:";
        // before anything is read or marked: a second server must not touch the first one's runs
        let lock = if memory { None } else { Some(lock_file(path)?) };
        let conn = if memory {
            Connection::open_in_memory()
        } else {
            Connection::open(path)
        }
        .map_err(|e| format!("cannot open the database {}: {e}", path.display()))?;
        let setup = || -> rusqlite::Result<()> {
            // journal_mode answers with a row
            let _: String = conn.query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))?;
            conn.execute_batch("PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;")?;
            conn.busy_timeout(std::time::Duration::from_secs(5))?;
            let version: i64 = conn.query_row("PRAGMA user_version", [], |r| r.get(0))?;
            if version > SCHEMA_VERSION {
                return Err(rusqlite::Error::InvalidParameterName(format!(
                    "schema version {version} is newer than this server's {SCHEMA_VERSION}"
                )));
            }
            conn.execute_batch(SCHEMA)?;
            conn.execute_batch(&format!("PRAGMA user_version = {SCHEMA_VERSION}"))?;
            Ok(())
        };
        setup().map_err(|e| format!("database {}: {e}", path.display()))?;
        let db = Db {
            conn: Mutex::new(conn),
            _lock: lock,
        };
        let marked = db
            .mark_interrupted()
            .map_err(|e| format!("database {}: {e}", path.display()))?;
        Ok((db, marked))
    }

    fn conn(&self) -> std::sync::MutexGuard<'_, Connection> {
        self.conn.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Marks the runs a stopped server left `queued` or `running` as `interrupted`.
    pub fn mark_interrupted(&self) -> Result<usize, ApiError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(db_err)?;
        let n = tx
            .execute(
                "UPDATE episodes SET status = 'interrupted', updated_at = ?1,
                 error = 'the server stopped while this episode ran'
                 WHERE status IN ('queued', 'running')",
                params![now()],
            )
            .map_err(db_err)?;
        tx.commit().map_err(db_err)?;
        Ok(n)
    }

    /// Saves the given terrains once per database (the first start); `Ok(true)` if it did.
    pub fn seed_once(&self, key: &str, terrains: &[TerrainFile]) -> Result<bool, ApiError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(db_err)?;
        let done: Option<String> = tx
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .optional()
            .map_err(db_err)?;
        if done.is_some() {
            return Ok(false);
        }
        let t = now();
        let mut ids = vec![];
        for f in terrains {
            tx.execute(
                "INSERT INTO terrains (name, patches, body, created_at, updated_at)
                 VALUES (?1, ?2, ?3, ?4, ?4)",
                params![f.name, f.patches.len() as i64, f.to_json_pretty(), t],
            )
            .map_err(db_err)?;
            ids.push(tx.last_insert_rowid().to_string());
        }
        tx.execute(
            "INSERT INTO meta (key, value) VALUES (?1, ?2), (?3, ?4)",
            params![key, t.to_string(), DEMO_IDS_KEY, ids.join(",")],
        )
        .map_err(db_err)?;
        tx.commit().map_err(db_err)?;
        Ok(true)
    }

    /// Saves a new terrain; 400 if its name is too long or taken.
    pub fn insert_terrain(&self, f: &TerrainFile) -> Result<i64, ApiError> {
        check_name(&f.name)?;
        let mut c = self.conn();
        let tx = c.transaction().map_err(db_err)?;
        unique_name(&tx, &f.name, 0)?;
        let t = now();
        tx.execute(
            "INSERT INTO terrains (name, patches, body, created_at, updated_at)
             VALUES (?1, ?2, ?3, ?4, ?4)",
            params![f.name, f.patches.len() as i64, f.to_json_pretty(), t],
        )
        .map_err(db_err)?;
        let id = tx.last_insert_rowid();
        tx.commit().map_err(db_err)?;
        Ok(id)
    }

    /// Replaces a terrain; `Ok(false)` if there is none with that id; 400 if its name is too
    /// long or another terrain's.
    pub fn update_terrain(&self, id: i64, f: &TerrainFile) -> Result<bool, ApiError> {
        check_name(&f.name)?;
        let mut c = self.conn();
        let tx = c.transaction().map_err(db_err)?;
        unique_name(&tx, &f.name, id)?;
        let n = tx
            .execute(
                "UPDATE terrains SET name = ?1, patches = ?2, body = ?3, updated_at = ?4
                 WHERE id = ?5",
                params![
                    f.name,
                    f.patches.len() as i64,
                    f.to_json_pretty(),
                    now(),
                    id
                ],
            )
            .map_err(db_err)?;
        tx.commit().map_err(db_err)?;
        Ok(n == 1)
    }

    pub fn delete_terrain(&self, id: i64) -> Result<bool, ApiError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(db_err)?;
        let n = tx
            .execute("DELETE FROM terrains WHERE id = ?1", [id])
            .map_err(db_err)?;
        tx.commit().map_err(db_err)?;
        Ok(n == 1)
    }

    /// The stored text of a terrain file.
    pub fn terrain_text(&self, id: i64) -> Result<Option<String>, ApiError> {
        self.conn()
            .query_row("SELECT body FROM terrains WHERE id = ?1", [id], |r| {
                r.get(0)
            })
            .optional()
            .map_err(db_err)
    }

    /// A terrain file by id (the stored file was validated when saved).
    pub fn terrain(&self, id: i64) -> Result<Option<TerrainFile>, ApiError> {
        match self.terrain_text(id)? {
            None => Ok(None),
            Some(text) => TerrainFile::from_json(&text).map(Some).map_err(|e| {
                ApiError::internal(format!("stored terrain {id} does not read back: {e}"))
            }),
        }
    }

    pub fn list_terrains(&self) -> Result<Vec<TerrainSummary>, ApiError> {
        let c = self.conn();
        let demo_ids: Vec<i64> = c
            .query_row(
                "SELECT value FROM meta WHERE key = ?1",
                [DEMO_IDS_KEY],
                |r| r.get::<_, String>(0),
            )
            .optional()
            .map_err(db_err)?
            .map(|v| v.split(',').filter_map(|i| i.parse().ok()).collect())
            .unwrap_or_default();
        let mut st = c
            .prepare("SELECT id, name, patches, created_at, updated_at FROM terrains ORDER BY id")
            .map_err(db_err)?;
        let rows = st
            .query_map([], |r| {
                Ok(TerrainSummary {
                    id: r.get(0)?,
                    name: r.get(1)?,
                    patches: r.get::<_, i64>(2)? as usize,
                    created_at: r.get(3)?,
                    updated_at: r.get(4)?,
                    demo: false,
                })
            })
            .map_err(db_err)?;
        let mut rows = rows.collect::<Result<Vec<_>, _>>().map_err(db_err)?;
        for r in &mut rows {
            r.demo = demo_ids.contains(&r.id);
        }
        Ok(rows)
    }

    pub fn insert_episode(&self, e: &NewEpisode<'_>) -> Result<i64, ApiError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(db_err)?;
        tx.execute(
            "INSERT INTO episodes (status, terrain_id, terrain_name, method, config,
             cycles_requested, created_at, updated_at) VALUES ('queued', ?1, ?2, ?3, ?4, ?5, ?6, ?6)",
            params![
                e.terrain_id,
                e.terrain_name,
                e.method,
                e.config,
                e.cycles_requested as i64,
                now()
            ],
        )
        .map_err(db_err)?;
        let id = tx.last_insert_rowid();
        tx.commit().map_err(db_err)?;
        Ok(id)
    }

    /// Sets the status and the cycles done of a run that has not ended.
    pub fn episode_progress(&self, id: i64, status: &str, done: usize) -> Result<(), ApiError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(db_err)?;
        tx.execute(
            "UPDATE episodes SET status = ?1, cycles_done = ?2, updated_at = ?3 WHERE id = ?4",
            params![status, done as i64, now(), id],
        )
        .map_err(db_err)?;
        tx.commit().map_err(db_err)?;
        Ok(())
    }

    /// Ends a run: status, cycles done, summary, record and error in one transaction.
    pub fn finish_episode(
        &self,
        id: i64,
        status: &str,
        done: usize,
        summary: Option<&str>,
        record: Option<&str>,
        error: Option<&str>,
    ) -> Result<(), ApiError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(db_err)?;
        tx.execute(
            "UPDATE episodes SET status = ?1, cycles_done = ?2, summary = ?3, record = ?4,
             error = ?5, updated_at = ?6 WHERE id = ?7",
            params![status, done as i64, summary, record, error, now(), id],
        )
        .map_err(db_err)?;
        tx.commit().map_err(db_err)?;
        Ok(())
    }

    fn episode_row(r: &rusqlite::Row<'_>, with_record: bool) -> rusqlite::Result<EpisodeRow> {
        Ok(EpisodeRow {
            id: r.get(0)?,
            status: r.get(1)?,
            terrain_id: r.get(2)?,
            terrain_name: r.get(3)?,
            method: r.get(4)?,
            config: r.get(5)?,
            cycles_requested: r.get::<_, i64>(6)? as usize,
            cycles_done: r.get::<_, i64>(7)? as usize,
            summary: r.get(8)?,
            record: if with_record { r.get(12)? } else { None },
            error: r.get(9)?,
            created_at: r.get(10)?,
            updated_at: r.get(11)?,
        })
    }

    const EPISODE_COLUMNS: &'static str = "id, status, terrain_id, terrain_name, method, config,
        cycles_requested, cycles_done, summary, error, created_at, updated_at";

    pub fn episode(&self, id: i64, with_record: bool) -> Result<Option<EpisodeRow>, ApiError> {
        let record = if with_record { "record" } else { "NULL" };
        let sql = format!(
            "SELECT {}, {record} FROM episodes WHERE id = ?1",
            Self::EPISODE_COLUMNS
        );
        self.conn()
            .query_row(&sql, [id], |r| Self::episode_row(r, with_record))
            .optional()
            .map_err(db_err)
    }

    pub fn list_episodes(&self) -> Result<Vec<EpisodeRow>, ApiError> {
        let c = self.conn();
        let sql = format!(
            "SELECT {}, NULL FROM episodes ORDER BY id",
            Self::EPISODE_COLUMNS
        );
        let mut st = c.prepare(&sql).map_err(db_err)?;
        let rows = st
            .query_map([], |r| Self::episode_row(r, false))
            .map_err(db_err)?;
        rows.collect::<Result<Vec<_>, _>>().map_err(db_err)
    }

    pub fn delete_episode(&self, id: i64) -> Result<bool, ApiError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(db_err)?;
        let n = tx
            .execute("DELETE FROM episodes WHERE id = ?1", [id])
            .map_err(db_err)?;
        tx.commit().map_err(db_err)?;
        Ok(n == 1)
    }
}
