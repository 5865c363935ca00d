//! Recording one turntable station, as a state machine fed with samples and
//! the time (pure: no clock, no DDS). The paper's procedure is the default:
//! settle, then 8 s of data averaged per second into 8 samples.

use crate::core::attitude::{Attitude, STANDARD_GRAVITY};
use crate::core::stations::FitRow;
use nalgebra::Vector3;

/// One recorded station, as the journal keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedStation {
    pub id: u32,
    /// Reference angles, degrees, as requested.
    pub inclination_deg: f64,
    pub toolface_deg: f64,
    /// Averaged samples, m/s².
    pub samples: Vec<[f64; 3]>,
    /// 1σ of the raw samples per axis, m/s².
    pub spread: [f64; 3],
    /// Key of the request that recorded it (hex), or empty.
    pub request: String,
}

impl RecordedStation {
    pub fn mean(&self) -> [f64; 3] {
        let n = self.samples.len().max(1) as f64;
        std::array::from_fn(|k| self.samples.iter().map(|s| s[k]).sum::<f64>() / n)
    }
}

/// Fit rows from recorded stations.
pub fn fit_rows(stations: &[RecordedStation]) -> Vec<FitRow> {
    stations
        .iter()
        .flat_map(|s| {
            let reference = Attitude::from_degrees(s.inclination_deg, s.toolface_deg);
            s.samples.iter().map(move |a| FitRow {
                accel_g: Vector3::from(*a) / STANDARD_GRAVITY,
                reference,
            })
        })
        .collect()
}

/// The noise of one raw sample (g), pooled from the stations' spreads: the
/// rows are means of many, and their scatter is not what one live sample
/// carries. `None` where no station kept a spread.
pub fn sample_noise_g(stations: &[RecordedStation]) -> Option<f64> {
    let spreads: Vec<f64> = stations
        .iter()
        .filter(|s| s.spread.iter().any(|&v| v > 0.0))
        .flat_map(|s| s.spread)
        .collect();
    // Scaled by the largest, so that neither 1e300 nor 1e-300 over- or
    // underflows on the way.
    let largest = spreads.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (!spreads.is_empty()).then(|| {
        let mean_square =
            spreads.iter().map(|v| (v / largest).powi(2)).sum::<f64>() / spreads.len() as f64;
        largest * mean_square.sqrt() / STANDARD_GRAVITY
    })
}

/// Why a station request is refused before recording.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    #[error("{name} is {value}, not a finite number")]
    NotFinite { name: &'static str, value: f64 },
    #[error("inclination {rad:.6} rad ({:.3}°) is outside [0, 180°]", rad.to_degrees())]
    Inclination { rad: f64 },
    #[error("settle_time and duration must not be negative")]
    Negative,
    #[error("sample_count {0} exceeds 10000")]
    TooManySamples(u32),
    #[error("settle_time and duration are limited to an hour each")]
    TooLong,
}

/// Why a station was not recorded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordError {
    #[error("no data arriving on the IMU topic ({silent_s:.1} s without a sample)")]
    NoData { silent_s: f64 },
    #[error("no data arriving on the IMU topic (no sample in the {duration_s:.3} s of data)")]
    NoSample { duration_s: f64 },
    #[error(
        "samples stopped arriving mid-station ({into_s:.1} s into the {duration_s:.1} s of data)"
    )]
    Stopped { into_s: f64, duration_s: f64 },
    #[error(
        "samples stopped arriving mid-station: no sample in {from_s:.3}..{to_s:.3} s of the data"
    )]
    Gap { from_s: f64, to_s: f64 },
    #[error(
        "not static: spread {spread:.4} m/s² on axis {axis} exceeds static_spread_mps2 {limit}"
    )]
    NotStatic { spread: f64, axis: char, limit: f64 },
}

/// Defaults and limits of recording.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecorderSettings {
    pub settle_time_s: f64,
    pub duration_s: f64,
    pub sample_count: u32,
    /// Largest 1σ spread (m/s²) of the raw samples on any axis for a static tool.
    pub static_spread_mps2: f64,
    /// How long without a sample (s) counts as data no longer arriving.
    pub no_data_timeout_s: f64,
}

impl Default for RecorderSettings {
    fn default() -> Self {
        Self {
            settle_time_s: 2.0,
            duration_s: 8.0,
            sample_count: 8,
            static_spread_mps2: 0.05,
            no_data_timeout_s: 1.0,
        }
    }
}

/// A station request as the service gives it (radians and seconds; 0 = default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationRequest {
    pub inclination: f64,
    pub toolface: f64,
    pub settle_time_s: f64,
    pub sample_count: u32,
    pub duration_s: f64,
}

/// A checked request with its defaults filled in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationPlan {
    pub inclination_deg: f64,
    pub toolface_deg: f64,
    pub settle_time_s: f64,
    pub duration_s: f64,
    pub sample_count: u32,
}

pub fn plan(
    req: &StationRequest,
    settings: &RecorderSettings,
) -> Result<StationPlan, RequestError> {
    for (name, v) in [
        ("inclination", req.inclination),
        ("toolface", req.toolface),
        ("settle_time", req.settle_time_s),
        ("duration", req.duration_s),
    ] {
        if !v.is_finite() {
            return Err(RequestError::NotFinite { name, value: v });
        }
    }
    if !(0.0..=std::f64::consts::PI).contains(&req.inclination) {
        return Err(RequestError::Inclination {
            rad: req.inclination,
        });
    }
    if req.settle_time_s < 0.0 || req.duration_s < 0.0 {
        return Err(RequestError::Negative);
    }
    let or = |v: f64, d: f64| if v == 0.0 { d } else { v };
    let sample_count = if req.sample_count == 0 {
        settings.sample_count
    } else {
        req.sample_count
    };
    if sample_count > 10_000 {
        return Err(RequestError::TooManySamples(sample_count));
    }
    let duration_s = or(req.duration_s, settings.duration_s);
    if duration_s > 3600.0 || or(req.settle_time_s, settings.settle_time_s) > 3600.0 {
        return Err(RequestError::TooLong);
    }
    Ok(StationPlan {
        inclination_deg: req.inclination.to_degrees(),
        toolface_deg: crate::core::attitude::wrap_toolface(req.toolface).to_degrees(),
        settle_time_s: or(req.settle_time_s, settings.settle_time_s),
        duration_s,
        sample_count,
    })
}

/// What a finished recording gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Recorded {
    /// One mean per time bin, m/s².
    pub averaged: Vec<[f64; 3]>,
    /// 1σ of the raw samples per axis, m/s².
    pub spread: [f64; 3],
    pub raw_count: usize,
}

/// A station being recorded.
#[derive(Debug, Clone)]
pub struct Recording {
    pub plan: StationPlan,
    collect_from: f64,
    collect_until: f64,
    samples: Vec<(f64, [f64; 3])>,
    timeout: f64,
    static_spread: f64,
}

impl Recording {
    pub fn start(plan: StationPlan, settings: &RecorderSettings, now: f64) -> Self {
        let collect_from = now + plan.settle_time_s;
        Self {
            plan,
            collect_from,
            collect_until: collect_from + plan.duration_s,
            samples: Vec::new(),
            timeout: settings.no_data_timeout_s,
            static_spread: settings.static_spread_mps2,
        }
    }

    /// A sample that arrived at `now`.
    pub fn push(&mut self, now: f64, accel: [f64; 3]) {
        if now >= self.collect_from
            && now < self.collect_until
            && accel.iter().all(|v| v.is_finite())
        {
            self.samples.push((now, accel));
        }
    }

    /// `None` while recording; then the result or why there is none.
    pub fn poll(&self, now: f64) -> Option<Result<Recorded, RecordError>> {
        if now < self.collect_from {
            return None;
        }
        let last = self
            .samples
            .last()
            .map(|s| s.0)
            .unwrap_or(self.collect_from);
        if now - last > self.timeout && now < self.collect_until + self.timeout {
            return Some(Err(if self.samples.is_empty() {
                RecordError::NoData {
                    silent_s: now - last,
                }
            } else {
                RecordError::Stopped {
                    into_s: last - self.collect_from,
                    duration_s: self.plan.duration_s,
                }
            }));
        }
        if now < self.collect_until {
            return None;
        }
        Some(self.finish())
    }

    fn finish(&self) -> Result<Recorded, RecordError> {
        if self.samples.is_empty() {
            return Err(RecordError::NoSample {
                duration_s: self.plan.duration_s,
            });
        }
        let n = self.plan.sample_count as usize;
        let width = self.plan.duration_s / n as f64;
        let mut sums = vec![([0.0; 3], 0usize); n];
        for (t, a) in &self.samples {
            let k = (((t - self.collect_from) / width) as usize).min(n - 1);
            for (sum, v) in sums[k].0.iter_mut().zip(a) {
                *sum += v;
            }
            sums[k].1 += 1;
        }
        if let Some(k) = sums.iter().position(|s| s.1 == 0) {
            return Err(RecordError::Gap {
                from_s: k as f64 * width,
                to_s: (k + 1) as f64 * width,
            });
        }
        let count = self.samples.len() as f64;
        let mean: [f64; 3] =
            std::array::from_fn(|i| self.samples.iter().map(|s| s.1[i]).sum::<f64>() / count);
        let spread: [f64; 3] = std::array::from_fn(|i| {
            if self.samples.len() < 2 {
                0.0
            } else {
                (self
                    .samples
                    .iter()
                    .map(|s| (s.1[i] - mean[i]).powi(2))
                    .sum::<f64>()
                    / (count - 1.0))
                    .sqrt()
            }
        });
        if let Some(axis) = (0..3).find(|&i| spread[i] > self.static_spread) {
            return Err(RecordError::NotStatic {
                spread: spread[axis],
                axis: ['x', 'y', 'z'][axis],
                limit: self.static_spread,
            });
        }
        Ok(Recorded {
            averaged: sums.iter().map(|(s, c)| s.map(|v| v / *c as f64)).collect(),
            spread,
            raw_count: self.samples.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(i: f64) -> StationRequest {
        StationRequest {
            inclination: i,
            toolface: 0.5,
            settle_time_s: 0.5,
            sample_count: 0,
            duration_s: 0.0,
        }
    }

    #[test]
    fn the_raw_noise_comes_from_the_spread_not_the_scatter_of_the_means() {
        let station = |spread: [f64; 3]| RecordedStation {
            id: 0,
            inclination_deg: 10.0,
            toolface_deg: 0.0,
            samples: vec![[0.0, 0.0, -STANDARD_GRAVITY]; 8],
            spread,
            request: String::new(),
        };
        let g = STANDARD_GRAVITY;
        let noise = sample_noise_g(&[station([1e-4, 1e-4, 1e-4]), station([2e-4, 2e-4, 2e-4])]);
        assert!((noise.unwrap() - (2.5e-8f64).sqrt() / g).abs() < 1e-15);
        // Stations of an old journal without a spread say nothing.
        assert_eq!(sample_noise_g(&[station([0.0; 3])]), None);
        // Neither overflow nor underflow on the way: the fit then refuses
        // the number with the spreads named.
        let huge = sample_noise_g(&[station([1e300; 3])]).unwrap();
        let tiny = sample_noise_g(&[station([1e-300; 3])]).unwrap();
        assert!(huge.is_finite() && tiny > 0.0);
    }

    #[test]
    fn requests_are_checked_and_defaulted() {
        let s = RecorderSettings::default();
        let p = plan(&req(0.1), &s).unwrap();
        assert_eq!(
            (p.sample_count, p.duration_s, p.settle_time_s),
            (8, 8.0, 0.5)
        );
        assert!(
            plan(&req(f64::NAN), &s)
                .unwrap_err()
                .to_string()
                .contains("not a finite")
        );
        assert!(
            plan(&req(4.0), &s)
                .unwrap_err()
                .to_string()
                .contains("outside")
        );
        let mut r = req(0.1);
        r.settle_time_s = -1.0;
        assert!(plan(&r, &s).unwrap_err().to_string().contains("negative"));
    }

    #[test]
    fn averages_per_second_and_refuses_what_is_not_a_station() {
        let s = RecorderSettings::default();
        let p = plan(&req(0.1), &s).unwrap();
        let mut rec = Recording::start(p, &s, 0.0);
        let mut t = 0.0;
        while t < 9.0 {
            rec.push(t, [0.1 + if t < 4.5 { 0.0 } else { 1e-3 }, 0.0, -9.8]);
            if t < 8.4 {
                assert_eq!(rec.poll(t), None, "still recording at {t}");
            }
            t += 0.01;
        }
        let out = rec.poll(8.6).unwrap().unwrap();
        assert_eq!(out.averaged.len(), 8);
        assert!((out.averaged[0][0] - 0.1).abs() < 1e-12);
        assert!((out.averaged[7][0] - 0.101).abs() < 1e-12);
        assert!(out.raw_count > 790);
        // No data at all.
        let rec = Recording::start(p, &s, 0.0);
        assert_eq!(rec.poll(0.6), None);
        assert!(
            rec.poll(1.6)
                .unwrap()
                .unwrap_err()
                .to_string()
                .contains("no data arriving")
        );
        // Data that stops.
        let mut rec = Recording::start(p, &s, 0.0);
        for k in 0..100 {
            rec.push(0.5 + k as f64 * 0.01, [0.0, 0.0, -9.8]);
        }
        assert!(
            rec.poll(3.0)
                .unwrap()
                .unwrap_err()
                .to_string()
                .contains("stopped arriving")
        );
        // A moving tool.
        let mut rec = Recording::start(p, &s, 0.0);
        let mut t = 0.5;
        while t < 8.6 {
            rec.push(t, [(t * 7.0).sin(), 0.0, -9.8]);
            t += 0.01;
        }
        assert!(
            rec.poll(8.6)
                .unwrap()
                .unwrap_err()
                .to_string()
                .contains("not static")
        );
    }
}
