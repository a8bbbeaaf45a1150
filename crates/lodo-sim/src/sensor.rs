//! The LiDAR model: beam table, resolution, range limits, noise and return model, as data.
//!
//! The HDL-64E is a JSON file in `crates/lodo-sim/sensors/` compiled into the crate (fitted to kitti-mini). The other
//! built-in sensors (VLP-16, VLP-32C, HDL-32E, OS1-64, OS1-128) take their geometry — beam elevations, firings per
//! revolution, range limits — from the data-sheet tables of [`lodo_range::Sensor`], and the rest (noise, detection,
//! the KITTI car's hood and mount) from the HDL-64E model ([`SensorModel::from_geometry`]). Any other LiDAR is a new
//! JSON file, not new code ([`SensorModel::from_json`] reads any such file).

use serde::{Deserialize, Serialize};

use crate::SimError;

/// The car's own body as the sensor sees it: an elliptic hood at height `z_m` (LiDAR frame) in front of the
/// sensor that blocks the lowest beams looking forward, as in real KITTI scans.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EgoHood {
    /// Forward reach of the hood from the sensor, metres.
    pub x_m: f64,
    /// Half width of the hood, metres.
    pub half_width_m: f64,
    /// Height of the hood plane in the LiDAR frame (negative: below the sensor), metres.
    pub z_m: f64,
}

/// An azimuth sector in which the car body or the sensor mount hides every beam below an elevation (KITTI's
/// HDL-64E loses its lower beams towards the rear of the car).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlockedSector {
    /// Start azimuth in the LiDAR frame, degrees in [0, 360) counter-clockwise from forward (x).
    pub from_deg: f64,
    /// End azimuth, degrees in [0, 360); the sector runs counter-clockwise from `from_deg` to `to_deg`.
    pub to_deg: f64,
    /// Beams with an elevation below this are blocked, degrees.
    pub below_deg: f64,
}

impl BlockedSector {
    /// Whether a ray at azimuth `az_deg` (in [0, 360)) and elevation `elev_deg` is blocked.
    pub fn blocks(&self, az_deg: f64, elev_deg: f64) -> bool {
        if elev_deg >= self.below_deg {
            return false;
        }
        if self.from_deg <= self.to_deg {
            (self.from_deg..self.to_deg).contains(&az_deg)
        } else {
            az_deg >= self.from_deg || az_deg < self.to_deg
        }
    }
}

/// Returns whose reflectance the sensor reports as exactly 0 (KITTI: ~10 % of points; a few percent near the car,
/// half of those beyond 40 m). The probability is `base + (1 − base) · logistic((range − range_m) / width_m)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ZeroReflectance {
    /// Probability at short range.
    pub base: f64,
    /// Range at which half of the returns report 0, metres.
    pub range_m: f64,
    /// Width of the logistic rise, metres.
    pub width_m: f64,
}

impl ZeroReflectance {
    /// Probability that a return at `range_m` reports reflectance 0.
    pub fn probability(&self, range_m: f64) -> f64 {
        self.base + (1.0 - self.base) / (1.0 + (-(range_m - self.range_m) / self.width_m).exp())
    }
}

/// A spinning multi-beam LiDAR.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorModel {
    /// Short name (`hdl64e`).
    pub name: String,
    /// Where the numbers come from.
    #[serde(default)]
    pub description: String,
    /// Beam elevations in degrees, in the order the points are written (KITTI: top to bottom).
    pub elevations_deg: Vec<f64>,
    /// Firings per beam per revolution.
    pub azimuth_steps: u32,
    /// Revolutions per second (= scans per second).
    pub rotation_hz: f64,
    /// Returns nearer than this are discarded, metres.
    pub min_range_m: f64,
    /// Returns farther than this are discarded, metres.
    pub max_range_m: f64,
    /// Range noise standard deviation at zero range, metres.
    pub range_noise_m: f64,
    /// Additional range noise per metre of range.
    pub range_noise_per_m: f64,
    /// Standard deviation of a fixed per-beam range bias (calibration residual), metres.
    pub beam_bias_m: f64,
    /// Sensor height above the ground, metres.
    pub mount_height_m: f64,
    /// Range at which a surface of reflectivity 1 seen head-on is detected with probability 1/2, metres. The
    /// detection signal is `reflectivity · cos(incidence)^incidence_exponent · (detection_range_m / range)²`.
    pub detection_range_m: f64,
    /// Exponent of the incidence-angle cosine in the detection signal (1 = Lambertian; smaller is kinder to
    /// grazing ground returns).
    pub incidence_exponent: f64,
    /// Width of the detection threshold in log-signal units (logistic).
    pub detection_softness: f64,
    /// Probability that a return is lost at random.
    pub random_dropout: f64,
    /// The car body blocking low beams, if any.
    pub ego_hood: Option<EgoHood>,
    /// Per-beam probability of a return where one is possible (weaker lasers); empty = all 1.
    #[serde(default)]
    pub beam_return_rate: Vec<f64>,
    /// Per-beam origin offset in metres, perpendicular to the beam in its vertical plane (upwards for a positive
    /// value; the HDL-64E calibration's `vertOffsetCorrection`): the laser fires from
    /// `vo · (−sin v cos φ, −sin v sin φ, cos v)` instead of the sensor centre, so near points appear at a higher
    /// elevation than far ones. Empty = all 0.
    #[serde(default)]
    pub vertical_offsets_m: Vec<f64>,
    /// Azimuth sectors hidden by the car body or mount for the lower beams; empty = none.
    #[serde(default)]
    pub ego_blocked: Vec<BlockedSector>,
    /// Returns reported with reflectance 0, if modelled.
    #[serde(default)]
    pub zero_reflectance: Option<ZeroReflectance>,
    /// Pitch of the sensor against the car body, degrees (the LiDAR frame, and so the poses, include it).
    #[serde(default)]
    pub mount_pitch_deg: f64,
    /// Roll of the sensor against the car body, degrees.
    #[serde(default)]
    pub mount_roll_deg: f64,
    /// Scale from surface reflectivity to the reported reflectance channel.
    #[serde(default = "one")]
    pub reflectance_gain: f64,
}

fn one() -> f64 {
    1.0
}

const HDL64E_JSON: &str = include_str!("../sensors/hdl64e.json");

impl SensorModel {
    /// The names of the built-in sensors (those of [`lodo_range::Sensor::ALL`]).
    pub const BUILT_IN: [&'static str; 6] = ["hdl64e", "vlp16", "vlp32c", "hdl32e", "os1-64", "os1-128"];

    /// A built-in sensor by name: the fitted HDL-64E, or another model of [`lodo_range::Sensor`] through
    /// [`SensorModel::from_geometry`].
    pub fn built_in(name: &str) -> Result<Self, SimError> {
        let unknown = || SimError::UnknownSensor { name: name.to_string(), known: Self::BUILT_IN.join(", ") };
        let geometry = lodo_range::Sensor::by_name(name).map_err(|_| unknown())?;
        let hdl64e = Self::from_json(HDL64E_JSON, "built-in hdl64e")?;
        if geometry.name == "hdl64e" {
            return Ok(hdl64e);
        }
        Ok(Self::from_geometry(&geometry, &hdl64e))
    }

    /// A sensor with the geometry of `geometry` (beam elevations, firings per revolution, rotation rate, range
    /// limits) and everything else from `template` (noise, detection model, dropout, reflectance, the car's hood,
    /// blocked sectors and mount). The template's per-beam tables (return rates, origin offsets) belong to its own
    /// beams and are dropped: every beam returns alike and fires from the sensor centre.
    pub fn from_geometry(geometry: &lodo_range::Sensor, template: &Self) -> Self {
        Self {
            name: geometry.name.to_string(),
            description: format!(
                "{}: geometry from lodo-range ({}); noise, detection, hood and mount of the built-in HDL-64E",
                geometry.model, geometry.source
            ),
            elevations_deg: geometry.elevations_deg.iter().map(|&e| f64::from(e)).collect(),
            azimuth_steps: geometry.firings_per_rev,
            rotation_hz: f64::from(geometry.rotation_hz),
            min_range_m: f64::from(geometry.min_range_m),
            max_range_m: f64::from(geometry.max_range_m),
            beam_return_rate: Vec::new(),
            vertical_offsets_m: Vec::new(),
            ..template.clone()
        }
    }

    /// The KITTI HDL-64E.
    pub fn hdl64e() -> Self {
        // The embedded file is checked by a unit test; fall back to an obviously broken model is impossible.
        Self::built_in("hdl64e").unwrap_or_else(|_| Self::minimal())
    }

    fn minimal() -> Self {
        Self {
            name: "invalid".into(),
            description: String::new(),
            elevations_deg: vec![0.0],
            azimuth_steps: 1,
            rotation_hz: 10.0,
            min_range_m: 1.0,
            max_range_m: 100.0,
            range_noise_m: 0.0,
            range_noise_per_m: 0.0,
            beam_bias_m: 0.0,
            mount_height_m: 1.73,
            detection_range_m: 150.0,
            incidence_exponent: 0.35,
            detection_softness: 0.3,
            random_dropout: 0.0,
            ego_hood: None,
            beam_return_rate: Vec::new(),
            vertical_offsets_m: Vec::new(),
            ego_blocked: Vec::new(),
            zero_reflectance: None,
            reflectance_gain: 1.0,
            mount_pitch_deg: 0.0,
            mount_roll_deg: 0.0,
        }
    }

    /// Parse and validate a sensor description. `origin` names the source in errors.
    pub fn from_json(text: &str, origin: &str) -> Result<Self, SimError> {
        let s: SensorModel = serde_json::from_str(text)
            .map_err(|e| SimError::BadSensor { origin: origin.to_string(), message: e.to_string() })?;
        s.validate().map_err(|message| SimError::BadSensor { origin: origin.to_string(), message })?;
        Ok(s)
    }

    /// Load a sensor: a built-in name, or a path to a JSON file.
    pub fn load(name_or_path: &str) -> Result<Self, SimError> {
        if lodo_range::Sensor::by_name(name_or_path).is_ok() {
            return Self::built_in(name_or_path);
        }
        let path = std::path::Path::new(name_or_path);
        if path.extension().is_some_and(|e| e == "json") {
            let text = std::fs::read_to_string(path)
                .map_err(|e| SimError::Io { path: path.to_path_buf(), source: e })?;
            return Self::from_json(&text, name_or_path);
        }
        Err(SimError::UnknownSensor { name: name_or_path.to_string(), known: Self::BUILT_IN.join(", ") })
    }

    /// Check the numbers are usable.
    pub fn validate(&self) -> Result<(), String> {
        if self.elevations_deg.is_empty() || self.elevations_deg.len() > 256 {
            return Err(format!("{} beams (need 1..=256)", self.elevations_deg.len()));
        }
        if self.elevations_deg.iter().any(|e| !e.is_finite() || e.abs() >= 90.0) {
            return Err("beam elevations must be finite and within (-90, 90) degrees".into());
        }
        if self.azimuth_steps == 0 || self.azimuth_steps > 100_000 {
            return Err(format!("azimuth_steps {} (need 1..=100000)", self.azimuth_steps));
        }
        let positive = [
            ("rotation_hz", self.rotation_hz),
            ("max_range_m", self.max_range_m),
            ("mount_height_m", self.mount_height_m),
            ("detection_range_m", self.detection_range_m),
            ("detection_softness", self.detection_softness),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, got {v}"));
            }
        }
        let non_negative = [
            ("min_range_m", self.min_range_m),
            ("range_noise_m", self.range_noise_m),
            ("range_noise_per_m", self.range_noise_per_m),
            ("beam_bias_m", self.beam_bias_m),
            ("incidence_exponent", self.incidence_exponent),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be a non-negative number, got {v}"));
            }
        }
        if self.min_range_m >= self.max_range_m {
            return Err("min_range_m must be below max_range_m".into());
        }
        if !self.beam_return_rate.is_empty() && self.beam_return_rate.len() != self.elevations_deg.len() {
            return Err(format!(
                "{} beam return rates for {} beams",
                self.beam_return_rate.len(),
                self.elevations_deg.len()
            ));
        }
        if !self.vertical_offsets_m.is_empty() && self.vertical_offsets_m.len() != self.elevations_deg.len() {
            return Err(format!(
                "{} vertical offsets for {} beams",
                self.vertical_offsets_m.len(),
                self.elevations_deg.len()
            ));
        }
        if self.vertical_offsets_m.iter().any(|o| !o.is_finite() || o.abs() > 1.0) {
            return Err("vertical offsets must be finite and within ±1 m".into());
        }
        if self.beam_return_rate.iter().any(|r| !(0.0..=1.0).contains(r)) {
            return Err("beam return rates must lie in [0, 1]".into());
        }
        for b in &self.ego_blocked {
            let ok = |a: f64| a.is_finite() && (0.0..360.0).contains(&a);
            if !(ok(b.from_deg) && ok(b.to_deg) && b.below_deg.is_finite()) {
                return Err(format!("blocked sector {b:?}: azimuths must lie in [0, 360)"));
            }
        }
        if let Some(z) = &self.zero_reflectance
            && !((0.0..=1.0).contains(&z.base)
                && z.range_m.is_finite()
                && z.width_m.is_finite()
                && z.width_m > 0.0)
        {
            return Err(format!("zero_reflectance {z:?}: base must lie in [0, 1] and width_m be positive"));
        }
        if !(self.reflectance_gain.is_finite() && self.reflectance_gain > 0.0) {
            return Err(format!("reflectance_gain must be positive, got {}", self.reflectance_gain));
        }
        if !(0.0..1.0).contains(&self.random_dropout) {
            return Err(format!("random_dropout {} outside [0, 1)", self.random_dropout));
        }
        Ok(())
    }

    /// Number of beams.
    pub fn beams(&self) -> usize {
        self.elevations_deg.len()
    }

    /// Rays per scan.
    pub fn rays_per_scan(&self) -> usize {
        self.beams() * self.azimuth_steps as usize
    }

    /// Origin offset of beam `b` (0 when not modelled).
    pub fn vertical_offset_m(&self, b: usize) -> f64 {
        self.vertical_offsets_m.get(b).copied().unwrap_or(0.0)
    }

    /// Duration of one sweep in seconds.
    pub fn sweep_s(&self) -> f64 {
        1.0 / self.rotation_hz
    }

    /// A copy with fewer beams and firings (every `beam_stride`-th beam, `azimuth_steps / az_divisor` steps), for
    /// fast tests.
    pub fn reduced(&self, beam_stride: usize, az_divisor: u32) -> Self {
        let mut s = self.clone();
        s.elevations_deg = self.elevations_deg.iter().step_by(beam_stride.max(1)).copied().collect();
        s.beam_return_rate = self.beam_return_rate.iter().step_by(beam_stride.max(1)).copied().collect();
        s.vertical_offsets_m = self.vertical_offsets_m.iter().step_by(beam_stride.max(1)).copied().collect();
        s.azimuth_steps = (self.azimuth_steps / az_divisor.max(1)).max(1);
        s.name = format!("{}-reduced", self.name);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_sectors_wrap_and_respect_elevation() {
        let rear = BlockedSector { from_deg: 150.0, to_deg: 210.0, below_deg: -19.0 };
        assert!(rear.blocks(180.0, -20.0));
        assert!(!rear.blocks(180.0, -18.0), "beams above the limit pass");
        assert!(!rear.blocks(100.0, -20.0));
        let front = BlockedSector { from_deg: 350.0, to_deg: 10.0, below_deg: 0.0 };
        assert!(front.blocks(355.0, -5.0) && front.blocks(5.0, -5.0));
        assert!(!front.blocks(20.0, -5.0) && !front.blocks(340.0, -5.0));
        let mut s = SensorModel::built_in("hdl64e").expect("valid");
        s.ego_blocked.push(BlockedSector { from_deg: 10.0, to_deg: 400.0, below_deg: 0.0 });
        assert!(s.validate().is_err(), "azimuth outside [0, 360) is rejected");
    }

    #[test]
    fn zero_reflectance_rises_with_range() {
        let z = ZeroReflectance { base: 0.05, range_m: 48.0, width_m: 9.0 };
        assert!((z.probability(0.0) - 0.05).abs() < 0.01);
        assert!((z.probability(48.0) - 0.525).abs() < 1e-9);
        assert!(z.probability(100.0) > 0.99);
        let mut s = SensorModel::built_in("hdl64e").expect("valid");
        s.zero_reflectance = Some(ZeroReflectance { base: 0.05, range_m: 48.0, width_m: 0.0 });
        assert!(s.validate().is_err(), "zero width is rejected");
    }

    #[test]
    fn built_in_hdl64e_is_valid() {
        let s = SensorModel::built_in("hdl64e").expect("valid");
        assert_eq!(s.beams(), 64);
        assert!(s.elevations_deg.windows(2).all(|w| w[0] > w[1]), "top to bottom");
        // Laser elevations (cone fits of kitti-mini): +1.9° … −25.1°; seen from the frame origin the top ring
        // appears above +2° because its laser sits 0.21 m higher.
        assert!(s.elevations_deg[0] > 1.5 && s.elevations_deg[63] < -24.0);
        assert_eq!(s.vertical_offsets_m.len(), 64);
        assert!(s.vertical_offsets_m[..32].iter().all(|&o| (0.19..0.22).contains(&o)), "upper block");
        assert!(s.vertical_offsets_m[32..].iter().all(|&o| (0.1..0.18).contains(&o)), "lower block");
        let apparent_deg = |r: f64| {
            let (v, vo) = (s.elevations_deg[0].to_radians(), s.vertical_offsets_m[0]);
            (r * v.sin() + vo * v.cos()).atan2(r * v.cos() - vo * v.sin()).to_degrees()
        };
        assert!(apparent_deg(10.0) > 3.0 && apparent_deg(100.0) < 2.1, "near points appear higher");
        let mut bad = s.clone();
        bad.vertical_offsets_m.pop();
        assert!(bad.validate().is_err(), "one offset per beam");
        assert!(matches!(SensorModel::built_in("vlp7"), Err(SimError::UnknownSensor { .. })));
    }

    #[test]
    fn built_in_models_take_the_range_tables() {
        for name in SensorModel::BUILT_IN {
            let s = SensorModel::built_in(name).expect("valid");
            s.validate().expect("valid");
            let g = lodo_range::Sensor::by_name(name).expect("known");
            assert_eq!(s.name, g.name);
            assert_eq!(s.beams(), g.beams(), "{name}");
            assert!(s.elevations_deg.windows(2).all(|w| w[0] > w[1]), "{name}: top to bottom");
            if name != "hdl64e" {
                assert_eq!(s.azimuth_steps, g.firings_per_rev);
                assert!(s.vertical_offsets_m.is_empty() && s.beam_return_rate.is_empty());
            }
        }
        assert_eq!(SensorModel::load("vlp16").expect("built in").beams(), 16);
        let err = SensorModel::load("vlp7").expect_err("unknown").to_string();
        assert!(err.contains("vlp16") && err.contains("os1-128"), "{err}");
    }

    #[test]
    fn bad_json_is_rejected_with_reason() {
        let mut s = SensorModel::hdl64e();
        s.max_range_m = -1.0;
        let text = serde_json::to_string(&s).expect("json");
        let err = SensorModel::from_json(&text, "test").expect_err("invalid");
        assert!(err.to_string().contains("max_range_m"), "{err}");
        assert!(SensorModel::from_json("{", "x").is_err());
    }
}
