//! The machine's memory, so that a setting whose memory need exceeds it is refused
//! before any work starts (with the estimate in the message) instead of aborting in
//! an allocation or being killed hours later.

use crate::error::{Error, Result};

/// Total physical memory in bytes (`MemTotal` of `/proc/meminfo`); `None` where it
/// cannot be read, and then no estimate is refused.
pub fn total_bytes() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// `bytes` in the largest unit that keeps it ≥ 1 (`"80.0 GB"`, decimal units).
///
/// ```
/// assert_eq!(ebpilco_api::memory::format_bytes(8.0e10), "80.0 GB");
/// assert_eq!(ebpilco_api::memory::format_bytes(512.0), "512 B");
/// ```
pub fn format_bytes(bytes: f64) -> String {
    let units = [("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)];
    for (unit, size) in units {
        if bytes >= size {
            return format!("{:.1} {unit}", bytes / size);
        }
    }
    format!("{bytes:.0} B")
}

/// Refuses work whose memory estimate `bytes` exceeds `total` (the machine's memory
/// by [`total_bytes`]): the error, under `key`, says what needs how much and `advice`.
///
/// ```
/// use ebpilco_api::memory::check_fits;
/// assert!(check_fits("k", "a table", 1.0e3, Some(1.0e9), "").is_ok());
/// let err = check_fits("k", "a table", 2.0e9, Some(1.0e9), "make it smaller").unwrap_err();
/// assert!(err.to_string().contains("a table needs about 2.0 GB, more than this machine's 1.0 GB"));
/// ```
pub fn check_fits(key: &str, what: &str, bytes: f64, total: Option<f64>, advice: &str) -> Result<()> {
    match total {
        // A NaN estimate is refused too.
        Some(total) if bytes.is_nan() || bytes > total => {
            let advice = if advice.is_empty() {
                String::new()
            } else {
                format!("; {advice}")
            };
            Err(Error::invalid(
                key,
                format!(
                    "{what} needs about {}, more than this machine's {}{advice}",
                    format_bytes(bytes),
                    format_bytes(total)
                ),
            ))
        }
        _ => Ok(()),
    }
}
