//! Recipes for training corpora: many distinct worlds from one master seed.
//!
//! A corpus is a list of worlds; world `k` of master seed `s` gets a style (urban, suburban, open road in turn),
//! its own world seed, a [`WorldVariation`] of the style (terrain relief, speeds, stops, turns) and a perturbed
//! sensor mount (height, pitch, roll), all drawn from this crate's hash generator keyed by `(s, k)`, so a recipe
//! depends on nothing but those two numbers. Validation worlds come from the same recipe under a different
//! master seed, so no training world shares their seed.
//!
//! The ranges (per world, uniform): relief × 0.2–2.5 of the style's; speed × 0.55–1.15 of the style's (top speed
//! ≤ 16 m/s, i.e. 0–1.6 m per scan at 10 Hz: KITTI's fastest sequences move ≈ 1.3 m per scan); stop probability
//! 0–0.7 and turn probability 0.2–0.85 at intersections (city styles: a drive with many turns per kilometre, or
//! long straights); mount height 1.73 ± 0.2 m, pitch ± 1.0°, roll ± 0.5° (KITTI's HDL-64E sits at 1.73 m, level
//! to within a fraction of a degree; other cars differ).
//!
//! Platforms ([`WorldRecipe::with_platforms`]): world `k` of a corpus over platforms `P₀ … Pₙ₋₁` is carried by
//! `P_{⌊k/3⌋ mod n}`, so every three consecutive worlds (urban, suburban, open road) share a platform and `3n`
//! worlds cover every style with every platform. The other draws are those of [`WorldRecipe::new`]: a car-only
//! corpus is the corpus of before platforms. The speed factor scales a platform's speeds within its bounds; the
//! handheld sensor is carried at the walker's own height (1.4–1.6 m, the mount height's perturbation unused).

use crate::rng::{Rng, hash};
use crate::{Platform, SensorModel, Style, WorldVariation};

/// One world of a corpus.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldRecipe {
    /// World index within the corpus.
    pub index: u32,
    /// Style.
    pub style: Style,
    /// Seed of [`crate::build_world_varied`].
    pub world_seed: u64,
    /// Seed of the per-ray noise.
    pub noise_seed: u64,
    /// Variation of the style.
    pub variation: WorldVariation,
    /// The sensor with its perturbed mount.
    pub sensor: SensorModel,
}

impl WorldRecipe {
    /// World `index` of the corpus with master seed `seed`, on `base_sensor` (its mount perturbed).
    pub fn new(seed: u64, index: u32, base_sensor: &SensorModel) -> Self {
        let mut rng = Rng::new(hash(&[seed, u64::from(index), 0xC0_4B05]));
        let style = [Style::Urban, Style::Suburban, Style::Highway][(index % 3) as usize];
        let variation = WorldVariation {
            hilly_scale: rng.range(0.2, 2.5),
            speed_scale: rng.range(0.55, 1.15),
            stop_prob: Some(rng.range(0.0, 0.7)),
            turn_prob: Some(rng.range(0.2, 0.85)),
            route: crate::route::Route::RandomWalk,
            platform: crate::motion::Platform::Car,
        };
        let mut sensor = base_sensor.clone();
        sensor.mount_height_m += rng.range(-0.2, 0.2);
        sensor.mount_pitch_deg += rng.range(-1.0, 1.0);
        sensor.mount_roll_deg += rng.range(-0.5, 0.5);
        Self { index, style, world_seed: rng.next_u64(), noise_seed: rng.next_u64(), variation, sensor }
    }

    /// World `index` of a corpus whose worlds take turns over `platforms` (three worlds, one of each style, per
    /// platform; an empty list means the car). The car's worlds are those of [`WorldRecipe::new`].
    pub fn with_platforms(seed: u64, index: u32, base_sensor: &SensorModel, platforms: &[Platform]) -> Self {
        let mut r = Self::new(seed, index, base_sensor);
        if !platforms.is_empty() {
            let platform = platforms[(index as usize / 3) % platforms.len()];
            r.variation.platform = platform;
            r.sensor = platform.carried_sensor(&r.sensor);
        }
        r
    }

    /// A one-line description (style, relief, speed, stops, turns, mount; the platform unless it is the car).
    pub fn describe(&self) -> String {
        let platform = match self.variation.platform {
            Platform::Car => String::new(),
            p => format!(" platform {}", p.name()),
        };
        format!(
            "{} relief×{:.2} speed×{:.2} stops {:.2} turns {:.2} mount {:.2} m pitch {:+.2}° roll {:+.2}°{platform}",
            self.style.name(),
            self.variation.hilly_scale,
            self.variation.speed_scale,
            self.variation.stop_prob.unwrap_or(f64::NAN),
            self.variation.turn_prob.unwrap_or(f64::NAN),
            self.sensor.mount_height_m,
            self.sensor.mount_pitch_deg,
            self.sensor.mount_roll_deg
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recipes_are_deterministic_distinct_and_in_range() {
        let base = SensorModel::hdl64e();
        let a: Vec<WorldRecipe> = (0..30).map(|k| WorldRecipe::new(7, k, &base)).collect();
        let b: Vec<WorldRecipe> = (0..30).map(|k| WorldRecipe::new(7, k, &base)).collect();
        assert_eq!(a, b);
        let other = WorldRecipe::new(8, 0, &base);
        assert_ne!(other.world_seed, a[0].world_seed);
        let mut seeds: Vec<u64> = a.iter().map(|r| r.world_seed).collect();
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!(seeds.len(), 30);
        for r in &a {
            r.variation.validate().expect("valid variation");
            r.sensor.validate().expect("valid sensor");
            assert!((base.mount_height_m - r.sensor.mount_height_m).abs() <= 0.2);
            assert!((r.sensor.mount_pitch_deg - base.mount_pitch_deg).abs() <= 1.0);
            assert!((r.sensor.mount_roll_deg - base.mount_roll_deg).abs() <= 0.5);
        }
        assert_eq!(a.iter().filter(|r| r.style == Style::Highway).count(), 10);
    }

    #[test]
    fn platform_recipes_cover_every_style_with_every_platform() {
        let base = SensorModel::hdl64e();
        let all = Platform::ALL;
        let r: Vec<WorldRecipe> = (0..12).map(|k| WorldRecipe::with_platforms(5, k, &base, &all)).collect();
        let mut pairs: Vec<(Style, Platform)> = r.iter().map(|r| (r.style, r.variation.platform)).collect();
        pairs.sort_by_key(|(s, p)| (s.name(), p.name()));
        pairs.dedup();
        assert_eq!(pairs.len(), 12);
        // The car's worlds are the worlds of before platforms; the others differ in platform (and sensor) only.
        for (k, w) in r.iter().enumerate() {
            let plain = WorldRecipe::new(5, k as u32, &base);
            assert_eq!(w.world_seed, plain.world_seed);
            assert_eq!(w.variation, WorldVariation { platform: w.variation.platform, ..plain.variation });
            if w.variation.platform == Platform::Car {
                assert_eq!(*w, plain);
                assert!(!w.describe().contains("platform"));
            } else {
                assert!(w.describe().ends_with(w.variation.platform.name()), "{}", w.describe());
            }
        }
        assert_eq!(WorldRecipe::with_platforms(5, 4, &base, &[]), WorldRecipe::new(5, 4, &base));
    }
}
