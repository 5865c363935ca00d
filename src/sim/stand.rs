//! A virtual turntable that moves: slews to a commanded attitude at a set
//! rate, settles, and reads back what its encoders say. Pure: the caller
//! passes the time; the randomness (positioning error) is a seeded `Rng`.

use crate::core::attitude::{Attitude, angle_difference, wrap_toolface};
use crate::sim::Turntable;
use crate::sim::rng::Rng;

/// Why the stand refuses a move.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StandError {
    #[error("target angles must be finite")]
    NotFinite,
    #[error(
        "inclination {inclination_deg:.3}° is outside the stand's range [{min_deg}, {max_deg}]°"
    )]
    OutOfRange {
        inclination_deg: f64,
        min_deg: f64,
        max_deg: f64,
    },
    #[error("the stand is still moving")]
    Moving,
}

/// What the stand can reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandLimits {
    pub min_inclination_deg: f64,
    pub max_inclination_deg: f64,
}

impl Default for StandLimits {
    fn default() -> Self {
        Self {
            min_inclination_deg: 0.0,
            max_inclination_deg: 180.0,
        }
    }
}

impl StandLimits {
    pub fn check(&self, inclination_deg: f64, toolface_deg: f64) -> Result<(), StandError> {
        if !inclination_deg.is_finite() || !toolface_deg.is_finite() {
            return Err(StandError::NotFinite);
        }
        if !(self.min_inclination_deg..=self.max_inclination_deg).contains(&inclination_deg) {
            return Err(StandError::OutOfRange {
                inclination_deg,
                min_deg: self.min_inclination_deg,
                max_deg: self.max_inclination_deg,
            });
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct Motion {
    from: Attitude,
    to_true: Attitude,
    to_reading: Attitude,
    start: f64,
    arrive: f64,
    settled_at: f64,
}

#[derive(Debug, Clone)]
pub struct Stand {
    turntable: Turntable,
    slew_deg_s: f64,
    settle_s: f64,
    limits: StandLimits,
    rest_true: Attitude,
    rest_reading: Attitude,
    motion: Option<Motion>,
}

impl Stand {
    pub fn new(
        turntable: Turntable,
        slew_deg_s: f64,
        settle_s: f64,
        limits: StandLimits,
        start: Attitude,
    ) -> Self {
        Self {
            turntable,
            slew_deg_s,
            settle_s,
            limits,
            rest_true: start,
            rest_reading: start,
            motion: None,
        }
    }

    /// Changes slew rate and settle time for the next move.
    pub fn set_rates(&mut self, slew_deg_s: f64, settle_s: f64) {
        self.slew_deg_s = slew_deg_s;
        self.settle_s = settle_s;
    }

    /// Starts a move; returns when the stand will have arrived and settled.
    pub fn command(
        &mut self,
        target: Attitude,
        now: f64,
        rng: &mut Rng,
    ) -> Result<f64, StandError> {
        self.limits.check(
            target.inclination.to_degrees(),
            target.toolface.to_degrees(),
        )?;
        if self.moving(now) {
            return Err(StandError::Moving);
        }
        let from = self.true_attitude(now);
        let (reading, truth) = self.turntable.position(target, rng);
        let di = (reading.inclination - from.inclination).abs().to_degrees();
        let dt = angle_difference(reading.toolface, from.toolface)
            .abs()
            .to_degrees();
        let travel = di.max(dt) / self.slew_deg_s;
        self.rest_true = truth;
        self.rest_reading = reading;
        self.motion = Some(Motion {
            from,
            to_true: truth,
            to_reading: reading,
            start: now,
            arrive: now + travel,
            settled_at: now + travel + self.settle_s,
        });
        Ok(now + travel + self.settle_s)
    }

    pub fn moving(&self, now: f64) -> bool {
        self.motion.is_some_and(|m| now < m.settled_at)
    }

    fn interpolate(from: Attitude, to: Attitude, s: f64) -> Attitude {
        Attitude {
            inclination: from.inclination + (to.inclination - from.inclination) * s,
            toolface: wrap_toolface(
                from.toolface + angle_difference(to.toolface, from.toolface) * s,
            ),
        }
    }

    /// Where the tool really is.
    pub fn true_attitude(&self, now: f64) -> Attitude {
        match self.motion {
            Some(m) if now < m.arrive => {
                let s = ((now - m.start) / (m.arrive - m.start)).clamp(0.0, 1.0);
                Self::interpolate(m.from, m.to_true, s)
            }
            _ => self.rest_true,
        }
    }

    /// What the encoders read, and whether the stand has settled.
    pub fn reading(&self, now: f64) -> (Attitude, bool) {
        match self.motion {
            Some(m) if now < m.arrive => {
                let s = ((now - m.start) / (m.arrive - m.start)).clamp(0.0, 1.0);
                (Self::interpolate(m.from, m.to_reading, s), false)
            }
            Some(m) if now < m.settled_at => (self.rest_reading, false),
            _ => (self.rest_reading, true),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slews_settles_and_refuses_what_it_cannot_reach() {
        let mut rng = Rng::new(1);
        let mut stand = Stand::new(
            Turntable::REAL,
            10.0,
            0.5,
            StandLimits::default(),
            Attitude::from_degrees(0.0, 0.0),
        );
        let done = stand
            .command(Attitude::from_degrees(10.0, 5.0), 0.0, &mut rng)
            .unwrap();
        assert!((done - 1.5).abs() < 0.01, "{done}");
        assert!(stand.moving(0.5) && !stand.reading(0.5).1);
        assert!(
            stand
                .command(Attitude::from_degrees(20.0, 0.0), 0.5, &mut rng)
                .is_err()
        );
        let mid = stand.true_attitude(0.5).inclination.to_degrees();
        assert!((mid - 5.0).abs() < 0.01, "{mid}");
        let (reading, settled) = stand.reading(2.0);
        assert!(settled);
        assert!((reading.inclination.to_degrees() - 10.008).abs() < 1e-9);
        let truth = stand.true_attitude(2.0);
        assert!((truth.inclination - reading.inclination).abs() < 1e-4);
        let e = stand
            .command(Attitude::from_degrees(181.0, 0.0), 3.0, &mut rng)
            .unwrap_err()
            .to_string();
        assert!(e.contains("outside"), "{e}");
    }
}
