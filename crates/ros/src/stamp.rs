//! Default output names that carry a timestamp, rosbag2's way (`rosbag2_2026_12_16-15_26_10`), so
//! the documented commands can run again without "already exists". Times are UTC (the nodes carry
//! no time-zone database), and a launch gives all its nodes one stamp (`LAUNCH_STAMP_VAR`) so a
//! run's bag and run folder share it.

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// Set by `softmanip launch` for its nodes: the stamp their default output names use.
pub const LAUNCH_STAMP_VAR: &str = "SOFTMANIP_LAUNCH_STAMP";

/// `YYYY_MM_DD-HH_MM_SS` of `seconds` since the Unix epoch (UTC).
pub fn format_stamp(seconds: u64) -> String {
    let (days, rest) = (seconds / 86_400, seconds % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}_{month:02}_{day:02}-{:02}_{:02}_{:02}",
        rest / 3600,
        rest / 60 % 60,
        rest % 60
    )
}

/// The stamp for default names: the launch's, else now.
pub fn current_stamp() -> String {
    std::env::var(LAUNCH_STAMP_VAR)
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| {
            let now = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_secs());
            format_stamp(now)
        })
}

/// `dir/prefix_STAMP`, or with `_2`, `_3`, … appended when that already exists (two runs in
/// one second).
pub fn timestamped(dir: &Path, prefix: &str, stamp: &str) -> PathBuf {
    let first = dir.join(format!("{prefix}_{stamp}"));
    if !first.exists() {
        return first;
    }
    (2..)
        .map(|k| dir.join(format!("{prefix}_{stamp}_{k}")))
        .find(|p| !p.exists())
        .unwrap_or(first)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_are_utc_calendar_times() {
        assert_eq!(format_stamp(0), "1970_01_01-00_00_00");
        // 2026-12-16 15:26:10 UTC
        assert_eq!(format_stamp(1_797_434_770), "2026_12_16-15_26_10");
        // A leap day.
        assert_eq!(format_stamp(951_782_400), "2000_02_29-00_00_00");
    }

    #[test]
    fn a_taken_name_gets_a_counter() {
        let dir = std::env::temp_dir().join(format!("softmanip-stamp-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let a = timestamped(&dir, "rosbag2", "2026_01_01-00_00_00");
        assert_eq!(a, dir.join("rosbag2_2026_01_01-00_00_00"));
        std::fs::create_dir(&a).unwrap();
        let b = timestamped(&dir, "rosbag2", "2026_01_01-00_00_00");
        assert_eq!(b, dir.join("rosbag2_2026_01_01-00_00_00_2"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
