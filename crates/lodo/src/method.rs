//! The methods and their defaults.

use lodo_mkp::{FrontEndConfig, Preset, SlideReference};
use lodo_register::{IcpMethod, IcpOdometryConfig};

// The variant docs are also the `lodo odometry --method` help (clap feature): they name the command's flags.
/// The odometry methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Method {
    /// SIFT MKPs (lodo-mkp front end) + RANSAC + Kabsch.
    MkpRansac,
    /// SIFT MKPs + RANSAC consensus + the paper's linearized system (§3.2), iterated.
    Linearized,
    /// Scan-to-scan ICP, point to point.
    IcpPo2po,
    /// ICP against a local map (the last scans, or a persistent voxel map: `--map`), point to plane.
    IcpPo2pl,
    /// Generalized ICP against a local map (`--map`).
    Gicp,
    /// MKP RANSAC estimate as the initial guess of a short point-to-plane ICP.
    Hybrid,
    /// LodoNet: SIFT MKPs + the trained selection / rotation / translation networks (--model RUN_DIR, default:
    /// the shipped model).
    Lodonet,
    /// LodoNet's selection network, then a weighted Kabsch on its top-k MKPs with the scores as weights,
    /// iteratively reweighted by a Geman–McClure kernel (`--irls-kernel-m`); no regressors (--model as lodonet).
    LodonetKabsch,
    /// Baseline without any sensor: constant velocity at the mean ground-truth motion of `--prior-sequences`
    /// (the training sequences), the same motion for every pair.
    CvPrior,
}

/// The vertical slide a method uses ([`Method::slide`]): [`FrontEndConfig::vertical_slide`],
/// [`FrontEndConfig::slide_reference`] and [`FrontEndConfig::slide_steepness`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slide {
    /// Slide at all.
    pub on: bool,
    /// The plane it levels against.
    pub reference: SlideReference,
    /// The least steepness of a surface it moves points on.
    pub steepness: f32,
}

impl Slide {
    /// Set these three fields of `config`.
    pub fn apply(self, config: &mut FrontEndConfig) {
        config.vertical_slide = self.on;
        config.slide_reference = self.reference;
        config.slide_steepness = self.steepness;
    }
}

impl Method {
    /// Every method, in the order above.
    pub const ALL: [Method; 9] = [
        Self::MkpRansac,
        Self::Linearized,
        Self::IcpPo2po,
        Self::IcpPo2pl,
        Self::Gicp,
        Self::Hybrid,
        Self::Lodonet,
        Self::LodonetKabsch,
        Self::CvPrior,
    ];

    /// The method's name on the command line (`mkp-ransac`, `icp-po2pl`, …; also [`std::fmt::Display`] and
    /// [`std::str::FromStr`]).
    pub fn name(self) -> &'static str {
        match self {
            Self::MkpRansac => "mkp-ransac",
            Self::Linearized => "linearized",
            Self::IcpPo2po => "icp-po2po",
            Self::IcpPo2pl => "icp-po2pl",
            Self::Gicp => "gicp",
            Self::Hybrid => "hybrid",
            Self::Lodonet => "lodonet",
            Self::LodonetKabsch => "lodonet-kabsch",
            Self::CvPrior => "cv-prior",
        }
    }

    /// Runs the SIFT MKP front end ([`crate::OdometryConfig::front_end`]).
    pub fn uses_front_end(self) -> bool {
        matches!(
            self,
            Self::MkpRansac | Self::Linearized | Self::Hybrid | Self::Lodonet | Self::LodonetKabsch
        )
    }

    /// Runs RANSAC on the MKPs ([`crate::OdometryConfig::ransac`]).
    pub fn uses_ransac(self) -> bool {
        matches!(self, Self::MkpRansac | Self::Linearized | Self::Hybrid)
    }

    /// Runs ICP odometry on the scans ([`crate::OdometryConfig::icp`]).
    pub fn uses_icp(self) -> bool {
        matches!(self, Self::IcpPo2po | Self::IcpPo2pl | Self::Gicp | Self::Hybrid)
    }

    /// Runs the trained networks ([`crate::OdometryConfig::model`]).
    pub fn uses_model(self) -> bool {
        matches!(self, Self::Lodonet | Self::LodonetKabsch)
    }

    /// The front-end preset the method uses unless told otherwise: the light one for the hybrid (its MKP
    /// estimate only has to land ICP in the right basin; the ICP refines it), the default one for the others.
    pub fn default_preset(self) -> Preset {
        if self == Self::Hybrid { Preset::Light } else { Preset::Default }
    }

    /// Whether the method slides MKPs on steep surfaces to their frame-i height unless told otherwise
    /// ([`FrontEndConfig::vertical_slide`]) when nothing is known of its model: only `lodonet-kabsch`. With a
    /// model, [`Self::model_vertical_slide`] decides for the network methods.
    pub fn default_vertical_slide(self) -> bool {
        self == Self::LodonetKabsch
    }

    /// [`Self::default_vertical_slide`] of a network method with a model whose training MKPs were made with the
    /// slide or not (`trained_with_slide`, [`lodo_model::config::InputConfig::vertical_slide`]): `lodonet` sees
    /// the front end its networks were trained on, `lodonet-kabsch` always slides (its solve is geometric).
    pub fn model_vertical_slide(self, trained_with_slide: bool) -> bool {
        self == Self::LodonetKabsch || (self == Self::Lodonet && trained_with_slide)
    }

    /// The plane a network method's slide levels against ([`FrontEndConfig::slide_reference`]) with a model whose
    /// training MKPs were slid against `trained` ([`lodo_model::config::InputConfig::slide_reference`]):
    /// `lodonet` slides as its networks were trained, `lodonet-kabsch` against the ground (the front end's
    /// default; its solve is geometric).
    pub fn model_slide_reference(self, trained: SlideReference) -> SlideReference {
        if self == Self::Lodonet { trained } else { SlideReference::default() }
    }

    /// The vertical slide, its plane and its steepness bound the method uses unless told otherwise, given what is
    /// known of its model (`trained`: its [`lodo_model::config::InputConfig`], `None` without a model): with a
    /// model [`Self::model_vertical_slide`] and [`Self::model_slide_reference`], `lodonet` at its training MKPs'
    /// steepness bound; without one [`Self::default_vertical_slide`] against the ground; otherwise the front end's
    /// default bound.
    pub fn slide(self, trained: Option<&lodo_model::config::InputConfig>) -> Slide {
        let default_steepness = FrontEndConfig::default().slide_steepness;
        match trained {
            Some(input) => Slide {
                on: self.model_vertical_slide(input.vertical_slide),
                reference: self.model_slide_reference(input.slide_reference),
                steepness: if self == Self::Lodonet { input.slide_steepness } else { default_steepness },
            },
            None => Slide {
                on: self.default_vertical_slide(),
                reference: SlideReference::default(),
                steepness: default_steepness,
            },
        }
    }

    /// Whether a network method averages over each pair and its mirror image unless told otherwise
    /// ([`crate::OdometryConfig::mirror_average`]) with a model trained with `config`: `lodonet` when the model
    /// was trained with mirror augmentation ([`lodo_model::config::TrainConfig::mirror`]), which asks its networks to
    /// treat a pair and its mirror image alike and the average makes them do so exactly; `lodonet-kabsch` never
    /// (averaging its selection's scores did not help its solve, docs/model.md).
    pub fn default_mirror_average(self, config: &lodo_model::LodoConfig) -> bool {
        self == Self::Lodonet && config.train.mirror.is_some_and(|f| f > 0.0)
    }

    /// Whether `lodonet` averages its selection's scores over each pair and its mirror image too unless told
    /// otherwise ([`crate::OdometryConfig::mirror_selection`]), given whether it averages its regressors
    /// (`mirror_average`): wherever it does, so that the whole estimate is mirror-equivariant and no yaw offset
    /// of one training run's selection reaches the trajectory (docs/model.md). Other methods never.
    pub fn default_mirror_selection(self, mirror_average: bool) -> bool {
        self == Self::Lodonet && mirror_average
    }

    /// The front end the method uses unless [`crate::OdometryConfig::front_end`] says otherwise
    /// ([`Self::default_preset`] with [`Self::default_vertical_slide`]); `None` for methods without one.
    pub fn default_front_end(self) -> Option<FrontEndConfig> {
        self.uses_front_end().then(|| FrontEndConfig {
            vertical_slide: self.default_vertical_slide(),
            ..FrontEndConfig::preset(self.default_preset())
        })
    }

    /// The ICP odometry the method uses unless [`crate::OdometryConfig::icp`] says otherwise; `None` for methods
    /// without ICP. All of them register against lodo-register's persistent voxel map with a constant-velocity
    /// guess (its defaults) with their cost, but icp-po2po against the last scan only (point-to-point against
    /// the centroids of a multi-scan map is biased by the map's sampling); the hybrid point to plane, as
    /// `icp-po2pl` (it starts from constant velocity too, and from its MKP estimate only where that is doubtful).
    pub fn default_icp(self) -> Option<IcpOdometryConfig> {
        let method = match self {
            Self::IcpPo2po => IcpMethod::PointToPoint,
            Self::IcpPo2pl | Self::Hybrid => IcpMethod::PointToPlane,
            Self::Gicp => IcpMethod::Gicp,
            _ => return None,
        };
        let mut cfg = IcpOdometryConfig::default();
        cfg.icp.method = method;
        if method == IcpMethod::PointToPoint {
            cfg.voxel_map = None;
            cfg.local_map_scans = 1;
        }
        Some(cfg)
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Method {
    type Err = crate::LodoError;
    fn from_str(s: &str) -> crate::Result<Self> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| crate::LodoError::UnknownMethod(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_network_defaults_follow_the_model() {
        let fast = lodo_model::LodoConfig::fast();
        let paper = lodo_model::LodoConfig::paper();
        assert!(
            Method::Lodonet.default_mirror_average(&fast),
            "fast preset: trained with mirror augmentation"
        );
        assert!(!Method::Lodonet.default_mirror_average(&paper));
        assert!(!Method::LodonetKabsch.default_mirror_average(&fast));
        assert!(Method::Lodonet.default_mirror_selection(true));
        assert!(!Method::Lodonet.default_mirror_selection(false));
        assert!(!Method::LodonetKabsch.default_mirror_selection(true));
        let mut input = fast.model.input;
        input.vertical_slide = false;
        input.slide_reference = SlideReference::Sensor;
        input.slide_steepness = lodo_mkp::LEGACY_SLIDE_STEEPNESS;
        let default_steepness = FrontEndConfig::default().slide_steepness;
        let slide = |on, reference, steepness| Slide { on, reference, steepness };
        // lodonet as its model was trained, lodonet-kabsch always slides against the ground at the front end's
        // default bound.
        let legacy = lodo_mkp::LEGACY_SLIDE_STEEPNESS;
        assert_eq!(Method::Lodonet.slide(Some(&input)), slide(false, SlideReference::Sensor, legacy));
        assert_eq!(
            Method::LodonetKabsch.slide(Some(&input)),
            slide(true, SlideReference::Ground, default_steepness)
        );
        input.vertical_slide = true;
        assert_eq!(Method::Lodonet.slide(Some(&input)), slide(true, SlideReference::Sensor, legacy));
        // Without a model: the method's own default.
        assert_eq!(Method::Lodonet.slide(None), slide(false, SlideReference::Ground, default_steepness));
        assert_eq!(Method::LodonetKabsch.slide(None), slide(true, SlideReference::Ground, default_steepness));
    }
}
