//! Where a report or a data set comes from: the commit the binary was built from, the date and the
//! machine, printed beside the command.

use std::time::{SystemTime, UNIX_EPOCH};

/// The commit of this build (`git rev-parse --short=12 HEAD`, `-dirty` with uncommitted changes to
/// tracked files, `unknown` outside a checkout).
pub const COMMIT: &str = env!("LGRHP_COMMIT");

/// `YYYY-MM-DD HH:MM UTC` of a Unix time.
pub fn utc(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // civil date from days since 1970-01-01 (H. Hinnant's algorithm)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02} UTC",
        rem / 3600,
        (rem % 3600) / 60
    )
}

/// Seconds since the Unix epoch.
pub fn now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// The machine: host name and the cores this process may use.
pub fn machine() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown host".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{host}, {cores} cores, {}", std::env::consts::ARCH)
}

/// `commit C, DATE, MACHINE`: the line reports print under their command.
pub fn line() -> String {
    format!("commit {COMMIT}, {}, {}", utc(now()), machine())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates() {
        assert_eq!(utc(0), "1970-01-01 00:00 UTC");
        assert_eq!(utc(951_782_400), "2000-02-29 00:00 UTC");
        // 2026-12-22 06:55:00 UTC
        assert_eq!(utc(1_797_922_500), "2026-12-22 06:55 UTC");
        assert!(!COMMIT.is_empty());
    }
}
