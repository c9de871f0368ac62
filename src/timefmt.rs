//! How rig and wall times are written for people: `hms` (`h:mm:ss`, progress bars and run
//! reports) and `duration` (`12.3 s`, `4m 05s`, `1h 02m 03s`, plan summaries). Text only; the
//! clocks themselves are the rig's and tokio's.

/// Seconds as `h:mm:ss`, rounded to the second (negative counts as 0).
pub fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// Seconds as `1h 02m 03s` (or `12.3 s` under a minute).
pub fn duration(s: f64) -> String {
    if !s.is_finite() {
        return format!("{s} s");
    }
    if s < 60.0 {
        return format!("{s:.1} s");
    }
    let t = s.round() as u64;
    let (h, m, sec) = (t / 3600, (t / 60) % 60, t % 60);
    if h > 0 {
        format!("{h}h {m:02}m {sec:02}s")
    } else {
        format!("{m}m {sec:02}s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_read_as_written_by_hand() {
        assert_eq!(hms(3725.4), "1:02:05");
        assert_eq!(hms(-3.0), "0:00:00");
        assert_eq!(duration(12.34), "12.3 s");
        assert_eq!(duration(245.0), "4m 05s");
        assert_eq!(duration(3723.0), "1h 02m 03s");
    }
}
