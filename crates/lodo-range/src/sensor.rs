//! LiDAR sensor models as data: beam elevations, firings per revolution, range limits, and the range image each
//! one projects into ([`Sensor::range_config`]).
//!
//! Every number below comes from the maker's data sheet or user manual named in [`Sensor::source`]; where the data
//! sheet gives only the field of view (Ouster), the beams are spread uniformly over it. Real units ship a per-unit
//! calibration (Velodyne's `db.xml` / Ouster's `beam_altitude_angles`): for exact rows on real data, build a
//! [`RangeConfig`] from that table instead, or fit one to the scans ([`Sensor::fit_from_scans`], a model named
//! `auto`: `--sensor auto`).
//!
//! The range image of every model is 1024 columns wide. Each sensor fires at least ~1000 times per beam and
//! revolution at 10 Hz (1024 for the OS1 in its default `1024x10` mode, 1800 for the VLP-16 / VLP-32C at 0.2°,
//! ~2170 for the HDL-32E / HDL-64E at ~0.17°), so every column of a beam's row gets a return where there is a
//! surface (a dense image, as the paper's 64 × 1024 is for the HDL-64E's ~2000 firings), and the front end's
//! SIFT and matching parameters, tuned in pixels on 1024 columns, keep their angular meaning. A wider image would
//! leave void columns between a VLP-16's firings that depth completion then fills with fake pixels.
//!
//! Rows: one per beam (a beam's elevation at its row's centre), except the HDL-64E, which keeps the paper's 64 rows
//! uniform over +3°…−25° (RangeNet++'s margin round the data sheet's +2°…−24.9°), bit-identical to
//! [`RangeConfig::default`]. Uniformly spaced beams map to uniform rows; the VLP-32C's non-uniform beams map through
//! its elevation table ([`RangeConfig::row_elevations_deg`]).

use crate::{RangeConfig, RangeError, ScanFit};

/// A spinning multi-beam LiDAR, as data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// Short name, as `--sensor` takes it (`hdl64e`).
    pub name: &'static str,
    /// Maker and model.
    pub model: &'static str,
    /// Beam elevations, degrees, top to bottom (strictly decreasing).
    pub elevations_deg: &'static [f32],
    /// Firings per beam and revolution at 10 Hz (the azimuth step is 360° / this).
    pub firings_per_rev: u32,
    /// Revolutions per second the figures above assume.
    pub rotation_hz: f32,
    /// Nearest return kept, metres (lodo's 1 m cut against returns off the vehicle; every data sheet's blind zone
    /// is nearer).
    pub min_range_m: f32,
    /// Farthest return, metres (the data sheet's range).
    pub max_range_m: f32,
    /// Range-image columns (see the module docs: 1024 for every model).
    pub image_width: usize,
    /// Where the numbers come from.
    pub source: &'static str,
}

/// HDL-64E: KITTI's sensor. Its beams are not uniform (upper block ~1/3°, lower ~1/2°); the range image ignores
/// that, as the paper does, and these elevations are the nominal 64 over the data sheet's +2°…−24.9°.
const HDL64E_ELEVATIONS: [f32; 64] = uniform::<64>(2.0, -24.9);
/// VLP-16: ±15° in 2° steps.
const VLP16_ELEVATIONS: [f32; 16] = uniform::<16>(15.0, -15.0);
/// HDL-32E: +10.67°…−30.67° in 1.33° steps.
const HDL32E_ELEVATIONS: [f32; 32] = uniform::<32>(10.67, -30.67);
/// VLP-32C (Ultra Puck) user manual, table "Laser ID and vertical angle", sorted top to bottom: dense (1/3°) round
/// the horizon, sparse towards +15° and −25°.
const VLP32C_ELEVATIONS: [f32; 32] = [
    15.0, 10.333, 7.0, 4.667, 3.333, 2.333, 1.667, 1.333, 1.0, 0.667, 0.333, 0.0, -0.333, -0.667, -1.0,
    -1.333, -1.667, -2.0, -2.333, -2.667, -3.0, -3.333, -3.667, -4.0, -4.667, -5.333, -6.148, -7.254, -8.843,
    -11.31, -15.639, -25.0,
];
/// OS1 (Rev 7 data sheet): vertical field of view 42.4° (+21.2°…−21.2°), beams uniform over it.
const OS1_64_ELEVATIONS: [f32; 64] = uniform::<64>(21.2, -21.2);
const OS1_128_ELEVATIONS: [f32; 128] = uniform::<128>(21.2, -21.2);

/// `N` elevations from `top` to `bottom` inclusive, equally spaced.
const fn uniform<const N: usize>(top: f32, bottom: f32) -> [f32; N] {
    let mut out = [0.0f32; N];
    let mut k = 0;
    while k < N {
        out[k] = top - (top - bottom) * k as f32 / (N - 1) as f32;
        k += 1;
    }
    out
}

impl Sensor {
    /// Velodyne HDL-64E (KITTI): the default.
    pub const HDL64E: Sensor = Sensor {
        name: "hdl64e",
        model: "Velodyne HDL-64E",
        elevations_deg: &HDL64E_ELEVATIONS,
        firings_per_rev: 2083,
        rotation_hz: 10.0,
        min_range_m: 1.0,
        max_range_m: 120.0,
        image_width: 1024,
        source: "HDL-64E S2/S3 data sheet: 64 lasers, vertical FoV +2.0°…−24.9°, azimuth resolution 0.08°–0.35° \
                 at 5–20 Hz (0.1728° at 10 Hz), range 120 m",
    };
    /// Velodyne VLP-16 (Puck).
    pub const VLP16: Sensor = Sensor {
        name: "vlp16",
        model: "Velodyne VLP-16",
        elevations_deg: &VLP16_ELEVATIONS,
        firings_per_rev: 1800,
        rotation_hz: 10.0,
        min_range_m: 1.0,
        max_range_m: 100.0,
        image_width: 1024,
        source: "VLP-16 data sheet: 16 channels, vertical FoV 30° (+15°…−15°), vertical resolution 2.0°, \
                 horizontal resolution 0.1°–0.4° at 5–20 Hz (0.2° at 10 Hz), range 100 m",
    };
    /// Velodyne VLP-32C (Ultra Puck).
    pub const VLP32C: Sensor = Sensor {
        name: "vlp32c",
        model: "Velodyne VLP-32C",
        elevations_deg: &VLP32C_ELEVATIONS,
        firings_per_rev: 1800,
        rotation_hz: 10.0,
        min_range_m: 1.0,
        max_range_m: 200.0,
        image_width: 1024,
        source: "VLP-32C data sheet / user manual: 32 channels, vertical FoV 40° (+15°…−25°) non-linear, minimum \
                 vertical resolution 0.33°, horizontal resolution 0.1°–0.4° at 5–20 Hz (0.2° at 10 Hz), range 200 m",
    };
    /// Velodyne HDL-32E.
    pub const HDL32E: Sensor = Sensor {
        name: "hdl32e",
        model: "Velodyne HDL-32E",
        elevations_deg: &HDL32E_ELEVATIONS,
        firings_per_rev: 2170,
        rotation_hz: 10.0,
        min_range_m: 1.0,
        max_range_m: 100.0,
        image_width: 1024,
        source: "HDL-32E data sheet / user manual: 32 lasers, vertical FoV +10.67°…−30.67° (1.33° steps), firing \
                 cycle 46.08 µs (2170 firings per revolution at 10 Hz, 0.166°), range 100 m",
    };
    /// Ouster OS1-64.
    pub const OS1_64: Sensor = Self::os1("os1-64", "Ouster OS1-64", &OS1_64_ELEVATIONS);
    /// Ouster OS1-128.
    pub const OS1_128: Sensor = Self::os1("os1-128", "Ouster OS1-128", &OS1_128_ELEVATIONS);

    /// An Ouster OS1 (Rev 7) with these beams, in its default `1024x10` mode.
    const fn os1(name: &'static str, model: &'static str, elevations_deg: &'static [f32]) -> Sensor {
        Sensor {
            name,
            model,
            elevations_deg,
            firings_per_rev: 1024,
            rotation_hz: 10.0,
            min_range_m: 1.0,
            max_range_m: 120.0,
            image_width: 1024,
            source: "OS1 Rev 7 data sheet: 64 or 128 channels, vertical FoV 42.4° (+21.2°…−21.2°, beams taken \
                     uniform), 512/1024/2048 columns at 10 Hz (1024x10 the default mode), range 120 m (80 % \
                     reflectivity, >90 % detection)",
        }
    }

    /// Every built-in model, the default first.
    pub const ALL: [Sensor; 6] =
        [Self::HDL64E, Self::VLP16, Self::VLP32C, Self::HDL32E, Self::OS1_64, Self::OS1_128];

    /// The names [`Sensor::by_name`] knows, comma-separated.
    pub fn names() -> String {
        Self::ALL.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
    }

    /// A built-in model by name (`hdl64e`, `vlp16`, `vlp32c`, `hdl32e`, `os1-64`, `os1-128`; case and `-`/`_`
    /// ignored, so `VLP-16` and `os1_64` work too).
    pub fn by_name(name: &str) -> Result<Sensor, RangeError> {
        let norm =
            |s: &str| s.chars().filter(|c| c.is_ascii_alphanumeric()).collect::<String>().to_lowercase();
        let want = norm(name);
        Self::ALL
            .iter()
            .find(|s| norm(s.name) == want)
            .copied()
            .ok_or_else(|| RangeError::UnknownSensor { name: name.to_string(), known: Self::names() })
    }

    /// Number of beams.
    pub fn beams(&self) -> usize {
        self.elevations_deg.len()
    }

    /// Azimuth step between two firings of a beam, degrees.
    pub fn azimuth_step_deg(&self) -> f32 {
        360.0 / self.firings_per_rev as f32
    }

    /// Whether the beams are equally spaced (to 1e-3°).
    pub fn is_uniform(&self) -> bool {
        let e = self.elevations_deg;
        let step = (e[0] - e[e.len() - 1]) / (e.len() - 1).max(1) as f32;
        e.windows(2).all(|w| ((w[0] - w[1]) - step).abs() < 1e-3)
    }

    /// The range image of this sensor: [`RangeConfig::default`] for the HDL-64E; else one row per beam, the beams
    /// at row centres (uniform rows for equally spaced beams, the elevation table otherwise), 1024 columns, the
    /// model's range limits, and the fit check ([`ScanFit`]) for its firings per column.
    pub fn range_config(&self) -> RangeConfig {
        self.range_config_at_width(self.image_width)
    }

    /// [`Self::range_config`] with `width` columns instead of [`Self::image_width`] (wider azimuth bins for fewer
    /// columns); the fit check expects the firings per column of that width. A width of 0 is taken as 1.
    pub fn range_config_at_width(&self, width: usize) -> RangeConfig {
        let width = width.max(1);
        let fit = Some(ScanFit {
            points_per_pixel: (self.firings_per_rev as f32 / width as f32).max(1.0),
            ..ScanFit::default()
        });
        if self.name == Self::HDL64E.name {
            return RangeConfig { width, fit, ..RangeConfig::default() };
        }
        let e = self.elevations_deg;
        let n = e.len();
        let (half_top, half_bottom) =
            if n > 1 { ((e[0] - e[1]) / 2.0, (e[n - 2] - e[n - 1]) / 2.0) } else { (0.5, 0.5) };
        RangeConfig {
            height: n,
            width,
            fov_up_deg: e[0] + half_top,
            fov_down_deg: e[n - 1] - half_bottom,
            min_range_m: self.min_range_m,
            max_range_m: self.max_range_m,
            row_elevations_deg: (!self.is_uniform()).then_some(self.elevations_deg),
            fit,
        }
    }
}

impl Default for Sensor {
    fn default() -> Self {
        Self::HDL64E
    }
}

impl std::fmt::Display for Sensor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

impl std::str::FromStr for Sensor {
    type Err = RangeError;
    fn from_str(s: &str) -> Result<Self, RangeError> {
        Self::by_name(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_narrower_image_expects_more_firings_per_column() {
        for s in Sensor::ALL {
            let (full, half) = (s.range_config(), s.range_config_at_width(s.image_width / 2));
            assert_eq!(half.width, s.image_width / 2, "{s}");
            assert_eq!(
                RangeConfig { width: full.width, fit: full.fit, ..half },
                full,
                "{s}: only the width and fit"
            );
            let ppp = |c: &RangeConfig| c.fit.expect("a sensor's config has a fit check").points_per_pixel;
            let want = (s.firings_per_rev as f32 / half.width as f32).max(1.0);
            assert!(
                (ppp(&half) - want).abs() < 1e-6 && ppp(&half) > ppp(&full),
                "{s}: {} vs {}",
                ppp(&half),
                ppp(&full)
            );
            half.validate().expect("valid config");
        }
        assert_eq!(Sensor::HDL64E.range_config_at_width(0).width, 1);
    }

    #[test]
    fn tables_are_sane() {
        let beams: Vec<(&str, usize)> = Sensor::ALL.iter().map(|s| (s.name, s.beams())).collect();
        assert_eq!(
            beams,
            [("hdl64e", 64), ("vlp16", 16), ("vlp32c", 32), ("hdl32e", 32), ("os1-64", 64), ("os1-128", 128)]
        );
        for s in Sensor::ALL {
            let e = s.elevations_deg;
            assert!(e.windows(2).all(|w| w[0] > w[1]), "{s}: elevations strictly decreasing");
            assert!(e.iter().all(|x| x.abs() < 45.0), "{s}");
            assert!(s.min_range_m > 0.0 && s.max_range_m > s.min_range_m, "{s}");
            assert!(s.firings_per_rev >= s.image_width as u32, "{s}: at least one firing per column");
            let cfg = s.range_config();
            cfg.validate().expect("valid config");
            assert!(cfg.fov_up_deg > e[0] && cfg.fov_down_deg < e[e.len() - 1], "{s}: beams inside the FoV");
            // Every beam lands in its own row, at the row's centre (uniform layouts) or exactly there (tables).
            if s.name != "hdl64e" {
                assert_eq!(cfg.height, s.beams());
                for (row, &elev) in e.iter().enumerate() {
                    let p = elev.to_radians();
                    let (_, v, _) = cfg.image_coords(10.0 * p.cos(), 0.0, 10.0 * p.sin()).expect("coords");
                    assert!((v - (row as f32 + 0.5)).abs() < 0.02, "{s} beam {row}: v {v}");
                }
            }
        }
        let v = Sensor::VLP16.elevations_deg;
        assert!(
            (v[0] - 15.0).abs() < 1e-6 && (v[15] + 15.0).abs() < 1e-6 && (v[0] - v[1] - 2.0).abs() < 1e-5
        );
        let h = Sensor::HDL32E.elevations_deg;
        assert!(
            (h[0] - 10.67).abs() < 1e-5
                && (h[31] + 30.67).abs() < 1e-5
                && (h[0] - h[1] - 1.3335).abs() < 1e-3
        );
        assert!(!Sensor::VLP32C.is_uniform() && Sensor::VLP32C.range_config().row_elevations_deg.is_some());
        assert!(Sensor::VLP16.is_uniform() && Sensor::VLP16.range_config().row_elevations_deg.is_none());
        assert_eq!(Sensor::OS1_128.range_config().height, 128);
    }

    #[test]
    fn hdl64e_is_the_unchanged_default() {
        assert_eq!(Sensor::default(), Sensor::HDL64E);
        let cfg = Sensor::HDL64E.range_config();
        assert_eq!(RangeConfig { fit: None, ..cfg }, RangeConfig::default());
        assert_eq!((cfg.height, cfg.width, cfg.fov_up_deg, cfg.fov_down_deg), (64, 1024, 3.0, -25.0));
    }

    #[test]
    fn lookup_by_name_lists_the_names() {
        assert_eq!(Sensor::by_name("vlp16"), Ok(Sensor::VLP16));
        assert_eq!(Sensor::by_name("VLP-16"), Ok(Sensor::VLP16));
        assert_eq!("os1_128".parse::<Sensor>(), Ok(Sensor::OS1_128));
        let err = Sensor::by_name("vlp7").expect_err("unknown");
        let msg = err.to_string();
        assert!(
            msg.contains("vlp7") && msg.contains("hdl64e, vlp16, vlp32c, hdl32e, os1-64, os1-128"),
            "{msg}"
        );
    }
}
