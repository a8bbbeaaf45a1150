//! Frame drops: scans a sensor driver lost, while the kept scans keep their true times and poses.
//!
//! A sequence is a run of scan slots at the scan rate (slot `k` at `k · period`); a dropped slot is simply not
//! written, the kept ones are numbered contiguously (`000000.bin`, `000001.bin`, …), and `times.txt` and the pose
//! file hold each kept scan's true time and pose, so a time-aware odometry sees gaps of whole periods. Slot 0 is
//! always kept (the sequence starts at time 0 with the identity pose); `frames` counts the kept scans, so a
//! sequence with drops lasts longer than one without.
//!
//! Two mechanisms, decided per slot in this order from one random stream of the seed:
//! - **bursts**: with probability `burst_prob` a burst starts at a slot and drops it and the next
//!   `L − 1` slots, `L` drawn uniformly from `burst_len` (a cable glitch, a dropped UDP stream);
//! - **random drops**: otherwise a slot is dropped with probability `rate`, independently of the others.
//!
//! A slot inside a burst draws nothing, so the same seed gives the same slots.

use crate::rng::Rng;
use crate::{Result, SimError};

/// Slots examined at most (the drop rates are bounded below 1, so this is reached only by absurd settings).
const MAX_SLOTS: u64 = 50_000_000;

/// Which scans are dropped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameDrops {
    /// Probability that a slot is dropped at random, in [0, 1).
    pub rate: f64,
    /// Probability that a burst of drops starts at a slot, in [0, 1).
    pub burst_prob: f64,
    /// Length of a burst in slots (min, max), 1 ≤ min ≤ max ≤ 1000.
    pub burst_len: (u32, u32),
}

impl Default for FrameDrops {
    /// No drops.
    fn default() -> Self {
        Self { rate: 0.0, burst_prob: 0.0, burst_len: (1, 1) }
    }
}

impl FrameDrops {
    /// Whether any scan can be dropped.
    pub fn any(&self) -> bool {
        self.rate > 0.0 || self.burst_prob > 0.0
    }

    /// Check the ranges ([`SimError::BadDropRate`] for a probability outside [0, 1)).
    pub fn validate(&self) -> Result<()> {
        for (what, p) in [("drop rate", self.rate), ("burst probability", self.burst_prob)] {
            if !(0.0..1.0).contains(&p) {
                return Err(SimError::BadDropRate { what, value: p });
            }
        }
        let (lo, hi) = self.burst_len;
        if lo == 0 || lo > hi || hi > 1000 {
            return Err(SimError::BadConfig(format!("burst length {lo}-{hi} outside 1 ≤ min ≤ max ≤ 1000")));
        }
        Ok(())
    }

    /// Parse `--drop-bursts`: `P:LEN` or `P:MIN-MAX` (burst probability per slot, burst length in scans), e.g.
    /// `0.02:5` or `0.02:3-8`; sets `burst_prob` and `burst_len`.
    pub fn parse_bursts(&mut self, text: &str) -> Result<()> {
        let bad = || {
            SimError::BadConfig(format!(
                "drop bursts `{text}`: expected P:LEN or P:MIN-MAX (e.g. 0.02:5 or 0.02:3-8)"
            ))
        };
        let (p, len) = text.split_once(':').ok_or_else(bad)?;
        let p: f64 = p.trim().parse().map_err(|_| bad())?;
        let (lo, hi) = match len.split_once('-') {
            Some((a, b)) => (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?),
            None => {
                let n: u32 = len.trim().parse().map_err(|_| bad())?;
                (n, n)
            }
        };
        self.burst_prob = p;
        self.burst_len = (lo, hi);
        self.validate()
    }

    /// The slots of the `frames` kept scans, rising, starting with 0; `seed` keys the random stream.
    pub fn kept_slots(&self, frames: usize, seed: u64) -> Result<Vec<u64>> {
        self.validate()?;
        if !self.any() {
            return Ok((0..frames as u64).collect());
        }
        let mut rng = Rng::new(seed);
        let mut kept = Vec::with_capacity(frames);
        if frames > 0 {
            kept.push(0);
        }
        let (mut slot, mut burst_left) = (0u64, 0u32);
        while kept.len() < frames {
            slot += 1;
            if slot > MAX_SLOTS {
                return Err(SimError::BadConfig(format!(
                    "{frames} kept scans need more than {MAX_SLOTS} slots with these drop settings"
                )));
            }
            if burst_left > 0 {
                burst_left -= 1;
            } else if rng.chance(self.burst_prob) {
                burst_left = rng.int(i64::from(self.burst_len.0), i64::from(self.burst_len.1)) as u32 - 1;
            } else if !rng.chance(self.rate) {
                kept.push(slot);
            }
        }
        Ok(kept)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bursts_parse_and_bad_values_are_refused() {
        let mut d = FrameDrops::default();
        d.parse_bursts("0.05:3-8").expect("parse");
        assert_eq!((d.burst_prob, d.burst_len), (0.05, (3, 8)));
        d.parse_bursts("0.1:4").expect("parse");
        assert_eq!(d.burst_len, (4, 4));
        for bad in ["0.1", "x:3", "0.1:0", "0.1:5-2", "1.0:3", "-0.1:3"] {
            assert!(FrameDrops::default().parse_bursts(bad).is_err(), "{bad}");
        }
        let d = FrameDrops { rate: 1.0, ..FrameDrops::default() };
        assert!(matches!(d.kept_slots(3, 1), Err(SimError::BadDropRate { .. })));
    }

    #[test]
    fn bursts_drop_runs_of_their_length() {
        let d = FrameDrops { rate: 0.0, burst_prob: 0.05, burst_len: (4, 4) };
        let kept = d.kept_slots(2000, 3).expect("slots");
        let gaps: Vec<u64> = kept.windows(2).map(|w| w[1] - w[0] - 1).filter(|g| *g > 0).collect();
        assert!(gaps.len() > 50, "{} bursts", gaps.len());
        // Back-to-back bursts merge into multiples of 4.
        assert!(gaps.iter().all(|g| g % 4 == 0), "{gaps:?}");
    }
}
