//! Static intervals in a continuous recording: where the tool stood still.
//!
//! A variance detector in the manner of imu_tk (Tedaldi, Pretto, Menegatti,
//! ICRA 2014): for every sample, the variance of each axis over a window
//! centred on it; the sample is static when the norm of those three
//! variances is below `threshold` times the recording's noise floor. The
//! floor is the 10th percentile of that norm over the whole recording, so the
//! recording need not begin at rest and any linear unit works. Runs of static
//! samples at least `min_duration_s` long are the intervals.

use nalgebra::Vector3;

/// How the detector decides; the defaults are what `tiltcal` uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorSettings {
    /// Width of the variance window, seconds.
    pub window_s: f64,
    /// Static when the variance norm is below this multiple of the floor.
    pub threshold: f64,
    /// Shortest run of static samples kept as an interval, seconds.
    pub min_duration_s: f64,
}

impl Default for DetectorSettings {
    fn default() -> Self {
        Self {
            window_s: 1.0,
            threshold: 6.0,
            min_duration_s: 1.0,
        }
    }
}

/// One static interval: the samples `first..=last` and their statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticInterval {
    pub first: usize,
    pub last: usize,
    pub start_s: f64,
    pub end_s: f64,
    /// Mean of the interval's samples, in the recording's unit.
    pub mean: Vector3<f64>,
    /// Standard deviation of one sample per axis, in the recording's unit.
    pub spread: Vector3<f64>,
}

impl StaticInterval {
    pub fn samples(&self) -> usize {
        self.last - self.first + 1
    }

    /// 100 samples over the first second with this mean and spread: for
    /// tests of what uses intervals.
    pub fn of_mean(mean: Vector3<f64>, spread: Vector3<f64>) -> Self {
        Self {
            first: 0,
            last: 99,
            start_s: 0.0,
            end_s: 1.0,
            mean,
            spread,
        }
    }
}

/// What the detector found, with the numbers it decided by.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub intervals: Vec<StaticInterval>,
    /// Norm of the per-axis variances at the floor (the 10th percentile of
    /// the windows that vary at all).
    pub floor: f64,
    /// `threshold * floor`: the norm below which a sample is static.
    pub limit: f64,
    /// Samples per window, from the recording's median sample period.
    pub window_samples: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectError {
    #[error("the recording has {0} samples; the detector needs at least 3 windows of samples")]
    TooShort(usize),
    #[error("sample {index}: time {time} s does not increase (the one before is {before} s)")]
    TimeNotIncreasing {
        index: usize,
        time: f64,
        before: f64,
    },
    #[error("sample {index}: not a finite number")]
    NonFinite { index: usize },
    #[error(
        "sample {index}: beyond {MAX_SAMPLE_MAGNITUDE:e} in magnitude, more than any sensor reads"
    )]
    Implausible { index: usize },
    #[error("{what} must be a positive number up to {max}, is {value}")]
    Setting {
        what: &'static str,
        value: f64,
        max: f64,
    },
    #[error(
        "the median sample period is {period_s:e} s, so the window of {window_s} s holds {samples:.1} samples (at least 3 are needed, and the period at least {MIN_PERIOD_S:e} s): is time_s in seconds?"
    )]
    Period {
        period_s: f64,
        window_s: f64,
        samples: f64,
    },
    #[error("the recording does not vary at all: no noise floor to detect rest against")]
    Constant,
}

/// Upper bounds of the settings: an hour's window, a threshold of a million
/// times the floor, a day's interval.
pub const MAX_WINDOW_S: f64 = 3600.0;
pub const MAX_THRESHOLD: f64 = 1e6;
pub const MAX_MIN_DURATION_S: f64 = 86_400.0;

/// The shortest sample period taken for seconds: 10 MHz. Anything faster
/// is a recording whose `time_s` is in another unit.
pub const MIN_PERIOD_S: f64 = 1e-7;

fn check_settings(s: &DetectorSettings) -> Result<(), DetectError> {
    for (what, value, max) in [
        ("the window (--window-s)", s.window_s, MAX_WINDOW_S),
        ("the threshold (--threshold)", s.threshold, MAX_THRESHOLD),
        (
            "the shortest interval (--min-interval-s)",
            s.min_duration_s,
            MAX_MIN_DURATION_S,
        ),
    ] {
        if !(value.is_finite() && value > 0.0 && value <= max) {
            return Err(DetectError::Setting { what, value, max });
        }
    }
    Ok(())
}

/// Larger than any sensor reads in any unit (a 32-bit counter is 4e9):
/// squared it would overflow the variance.
pub const MAX_SAMPLE_MAGNITUDE: f64 = 1e12;

fn check_input(times: &[f64], samples: &[Vector3<f64>]) -> Result<(), DetectError> {
    for (index, (t, a)) in times.iter().zip(samples).enumerate() {
        if !t.is_finite() || !a.iter().all(|v| v.is_finite()) {
            return Err(DetectError::NonFinite { index });
        }
        if a.iter().any(|v| v.abs() > MAX_SAMPLE_MAGNITUDE) {
            return Err(DetectError::Implausible { index });
        }
        if index > 0 && *t <= times[index - 1] {
            return Err(DetectError::TimeNotIncreasing {
                index,
                time: *t,
                before: times[index - 1],
            });
        }
    }
    Ok(())
}

/// Norm of the per-axis variance over a centred window, for every sample
/// (prefix sums; the window is clipped at the ends).
fn variance_norms(samples: &[Vector3<f64>], half: usize) -> Vec<f64> {
    // Prefix sums restart at every block of one window, each block centred
    // on its first sample: raw counts far from zero stay well conditioned,
    // and a wild sample (a glitch of 1e10) spoils only the windows near it,
    // not every sum after it. A window spans at most two blocks.
    let block = 2 * half + 1;
    let n = samples.len();
    let (mut sum, mut sum_sq) = (vec![Vector3::zeros(); n], vec![Vector3::zeros(); n]);
    for i in 0..n {
        let start = i - i % block;
        let d = samples[i] - samples[start];
        let (s, q) = if i == start {
            (Vector3::zeros(), Vector3::zeros())
        } else {
            (sum[i - 1], sum_sq[i - 1])
        };
        sum[i] = s + d;
        sum_sq[i] = q + d.component_mul(&d);
    }
    // Sums over lo..=hi within one block, about that block's first sample.
    let within = |lo: usize, hi: usize| {
        let before = if lo.is_multiple_of(block) {
            (Vector3::zeros(), Vector3::zeros())
        } else {
            (sum[lo - 1], sum_sq[lo - 1])
        };
        (
            sum[hi] - before.0,
            sum_sq[hi] - before.1,
            (hi - lo + 1) as f64,
        )
    };
    (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(half), (i + half).min(n - 1));
            let edge = hi - hi % block;
            let parts = if lo >= edge {
                vec![(within(lo, hi), samples[edge])]
            } else {
                vec![
                    (within(lo, edge - 1), samples[edge - block]),
                    (within(edge, hi), samples[edge]),
                ]
            };
            // Combine the parts about the first part's origin.
            let origin = parts[0].1;
            let (mut total, mut total_sq, mut count) = (Vector3::zeros(), Vector3::zeros(), 0.0);
            for ((s, q, m), at) in parts {
                let shift = at - origin;
                total += s + shift * m;
                total_sq += q + 2.0 * shift.component_mul(&s) + shift.component_mul(&shift) * m;
                count += m;
            }
            let mean = total / count;
            let variance = total_sq / count - mean.component_mul(&mean);
            variance.map(|v| v.max(0.0)).norm()
        })
        .collect()
}

fn interval(times: &[f64], samples: &[Vector3<f64>], first: usize, last: usize) -> StaticInterval {
    let part = &samples[first..=last];
    let n = part.len() as f64;
    let mean = part.iter().sum::<Vector3<f64>>() / n;
    let spread = (part
        .iter()
        .map(|a| (a - mean).component_mul(&(a - mean)))
        .sum::<Vector3<f64>>()
        / (n - 1.0).max(1.0))
    .map(f64::sqrt);
    StaticInterval {
        first,
        last,
        start_s: times[first],
        end_s: times[last],
        mean,
        spread,
    }
}

/// Finds the static intervals of a recording (times in seconds, increasing).
pub fn detect(
    times: &[f64],
    samples: &[Vector3<f64>],
    settings: &DetectorSettings,
) -> Result<Detection, DetectError> {
    check_settings(settings)?;
    check_input(times, samples)?;
    let n = samples.len().min(times.len());
    if n < 3 {
        return Err(DetectError::TooShort(n));
    }
    let mut periods: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    periods.sort_by(f64::total_cmp);
    let period = periods[periods.len() / 2];
    let per_window = settings.window_s / period;
    if period < MIN_PERIOD_S || per_window < 3.0 {
        return Err(DetectError::Period {
            period_s: period,
            window_s: settings.window_s,
            samples: per_window,
        });
    }
    if per_window * 3.0 > n as f64 {
        return Err(DetectError::TooShort(n));
    }
    let window_samples = (per_window.round() as usize) | 1;
    let norms = variance_norms(&samples[..n], window_samples / 2);
    // The floor among windows that vary at all: a quantised sensor at rest
    // can read the same count for a whole window.
    let mut sorted: Vec<f64> = norms.iter().copied().filter(|&v| v > 0.0).collect();
    if sorted.is_empty() {
        return Err(DetectError::Constant);
    }
    sorted.sort_by(f64::total_cmp);
    let floor = sorted[sorted.len() / 10];
    let limit = settings.threshold * floor;
    let min_samples = (settings.min_duration_s / period).ceil() as usize;
    let mut intervals = Vec::new();
    let mut start = None;
    // A loud sentinel after the end closes the last run.
    for (i, norm) in norms.iter().chain([f64::INFINITY].iter()).enumerate() {
        let quiet = *norm <= limit;
        match (quiet, start) {
            (true, None) => start = Some(i),
            (false, Some(first)) => {
                if i - first >= min_samples.max(2) {
                    intervals.push(interval(times, samples, first, i - 1));
                }
                start = None;
            }
            _ => {}
        }
    }
    Ok(Detection {
        intervals,
        floor,
        limit,
        window_samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rest, a move, rest: two intervals, their means, nothing in the move.
    #[test]
    fn finds_the_rests_between_moves() {
        let mut times = Vec::new();
        let mut samples = Vec::new();
        let mut noise = 0.0f64;
        for i in 0..1000 {
            let t = i as f64 * 0.01;
            noise = (noise * 7.31 + 0.37).fract();
            let jitter = (noise - 0.5) * 1e-3;
            let a = if t < 4.0 {
                Vector3::new(0.0, 0.0, 1.0)
            } else if t < 6.0 {
                let phase = (t - 4.0) / 2.0 * std::f64::consts::FRAC_PI_2;
                Vector3::new(phase.sin(), 0.0, phase.cos())
            } else {
                Vector3::new(1.0, 0.0, 0.0)
            };
            times.push(t);
            samples.push(a.add_scalar(jitter));
        }
        let found = detect(&times, &samples, &DetectorSettings::default()).unwrap();
        assert_eq!(found.intervals.len(), 2, "{found:?}");
        let (a, b) = (&found.intervals[0], &found.intervals[1]);
        assert!(a.end_s < 4.0 && b.start_s > 6.0, "{a:?} {b:?}");
        assert!((a.mean - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-3);
        assert!((b.mean - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-3);
    }

    /// The windowed variance is exact across block edges, and one wild
    /// sample spoils only the windows around it.
    #[test]
    fn the_variance_survives_offsets_and_glitches() {
        let samples: Vec<Vector3<f64>> = (0..1000)
            .map(|i| Vector3::repeat(33_000.0 + ((i * 7919) % 13) as f64))
            .collect();
        let direct = |i: usize, half: usize| {
            let (lo, hi) = (i.saturating_sub(half), (i + half).min(samples.len() - 1));
            let part = &samples[lo..=hi];
            let mean = part.iter().sum::<Vector3<f64>>() / part.len() as f64;
            (part
                .iter()
                .map(|a| (a - mean).component_mul(&(a - mean)))
                .sum::<Vector3<f64>>()
                / part.len() as f64)
                .norm()
        };
        let norms = variance_norms(&samples, 5);
        for (i, norm) in norms.iter().enumerate() {
            assert!(
                (norm - direct(i, 5)).abs() < 1e-6 * direct(i, 5).max(1.0),
                "{i}"
            );
        }
        let mut glitched = samples.clone();
        glitched[500] = Vector3::repeat(1e10);
        let spoiled = variance_norms(&glitched, 5);
        assert!(
            (spoiled[100] - norms[100]).abs() < 1e-6 && (spoiled[900] - norms[900]).abs() < 1e-6
        );
        assert!(spoiled[500] > 1e15);
    }

    #[test]
    fn bad_times_and_settings_are_refused_with_the_sample() {
        let samples = vec![Vector3::zeros(); 10];
        let mut times: Vec<f64> = (0..10).map(|i| i as f64).collect();
        times[4] = 2.0;
        let e = detect(&times, &samples, &DetectorSettings::default()).unwrap_err();
        assert_eq!(
            e,
            DetectError::TimeNotIncreasing {
                index: 4,
                time: 2.0,
                before: 3.0
            }
        );
        for window_s in [f64::NAN, 0.0, 1e17] {
            let bad = DetectorSettings {
                window_s,
                ..Default::default()
            };
            assert!(matches!(
                detect(&times, &samples, &bad),
                Err(DetectError::Setting { .. })
            ));
        }
        // Time in nanoseconds read as seconds: refused, not a window of 3.
        let ns: Vec<f64> = (0..100_000).map(|i| i as f64 * 1e7).collect();
        let varying: Vec<Vector3<f64>> = (0..100_000)
            .map(|i| Vector3::repeat((i % 7) as f64))
            .collect();
        let e = detect(&ns, &varying, &DetectorSettings::default()).unwrap_err();
        assert!(e.to_string().contains("is time_s in seconds"), "{e}");
    }
}
