//! The hole's data: a hole with its tie-on, runs of the sonde in it, and the stations taken
//! during a run (hole angles, their covariance and the QC inputs of each survey).

use serde::{Deserialize, Serialize};

/// A position in the local frame of the hole: north (true) and east of the origin (the
/// collar), and true vertical depth (positive down) below it, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Position {
    /// North of the origin, m.
    pub(crate) north_m: f64,
    /// East of the origin, m.
    pub(crate) east_m: f64,
    /// True vertical depth below the origin (positive down), m.
    pub(crate) tvd_m: f64,
}

/// The collar or tie-on point the trajectory starts from (hole angles).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TieOn {
    /// Measured depth along the hole, m.
    pub md_m: f64,
    /// Hole inclination, degrees (0 = vertically down).
    pub inclination_deg: f64,
    /// Hole azimuth (down-hole direction, clockwise from true North), degrees.
    pub azimuth_deg: f64,
    /// Position of the point.
    #[serde(flatten)]
    pub position: Position,
}

/// Where the hole's origin (north = east = TVD = 0: the collar) is on the map: projected grid
/// coordinates and elevation, metres (`docs/CONVENTIONS.md`, "Hole coordinates").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Collar {
    /// Grid easting, m.
    pub easting_m: f64,
    /// Grid northing, m.
    pub northing_m: f64,
    /// Elevation (height above the vertical datum, positive up), m.
    pub elevation_m: f64,
}

/// A point of the hole on the map: the collar's grid coordinates plus the point's
/// displacement from it, turned from true-north axes into grid axes by the convergence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GridPoint {
    /// Grid easting, m.
    pub easting_m: f64,
    /// Grid northing, m.
    pub northing_m: f64,
    /// Elevation (collar elevation − TVD), m.
    pub elevation_m: f64,
}

impl Collar {
    /// The grid coordinates of `p`, a displacement from the collar in true-north axes, with
    /// grid convergence γ (grid North γ east of true North; grid azimuth = true − γ): a
    /// horizontal offset d at true azimuth A lies at grid azimuth A − γ, so
    /// Δnorthing = N cos γ + E sin γ and Δeasting = E cos γ − N sin γ.
    pub(crate) fn locate(&self, p: Position, grid_convergence_deg: Option<f64>) -> GridPoint {
        let (sin_g, cos_g) = grid_convergence_deg.unwrap_or(0.0).to_radians().sin_cos();
        GridPoint {
            easting_m: self.easting_m + p.east_m * cos_g - p.north_m * sin_g,
            northing_m: self.northing_m + p.north_m * cos_g + p.east_m * sin_g,
            elevation_m: self.elevation_m - p.tvd_m,
        }
    }
}

/// Who drilled and surveyed the hole, for report headers (each optional).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Site {
    /// The operator (the mining or exploration company the hole is for).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub operator: Option<String>,
    /// The drilling contractor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub company: Option<String>,
    /// The rig.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig: Option<String>,
}

impl Site {
    /// Whether nothing is known.
    pub(crate) fn is_empty(&self) -> bool {
        self.operator.is_none() && self.company.is_none() && self.rig.is_none()
    }
}

/// A hole: its id, where its trajectory starts, and how to report it. Its JSON form is what
/// a run's start record in the journal carries (`docs/JOURNAL.md`); `collar` and `site` are
/// absent from records written before they existed and from holes without them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Hole {
    /// The hole's id (any text; the journal's `hole_id`).
    pub id: String,
    /// The tie-on, a position relative to the collar; `None`: at the collar (MD 0), in the
    /// direction of each run's shallowest station (`survey::default_tie_on`).
    pub tie_on: Option<TieOn>,
    /// Grid convergence γ, degrees: the angle from true North to grid North, positive when
    /// grid North lies east of true North. Grid azimuth = true azimuth − γ.
    pub grid_convergence_deg: Option<f64>,
    /// Azimuth of the vertical-section plane, degrees; `None`: the closure direction of the
    /// deepest station of the definitive run.
    pub vertical_section_azimuth_deg: Option<f64>,
    /// The collar's grid coordinates (`None`: unknown; outputs are collar-relative only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collar: Option<Collar>,
    /// Operator, drilling company and rig, where known.
    #[serde(default, skip_serializing_if = "Site::is_empty")]
    pub site: Site,
}

/// Which way the sonde travelled during a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunDirection {
    /// Going down: depths increase from station to station.
    #[default]
    In,
    /// Coming up: depths decrease from station to station.
    Out,
}

spelt!(
    RunDirection,
    "`in` or `out`: its one spelling in the journal, the control socket, the stations CSV, the \
     exports and on the command line (serde's names, which a test holds equal).",
    In => "in",
    Out => "out"
);

/// `as_str`, `Display` (padded, so widths apply) and `FromStr` (refusing with a [`NameError`])
/// of a two-valued setting, from its two spellings.
macro_rules! spelt {
    ($ty:ident, $doc:literal, $a:ident => $a_name:literal, $b:ident => $b_name:literal) => {
        impl $ty {
            #[doc = $doc]
            pub fn as_str(self) -> &'static str {
                match self {
                    $ty::$a => $a_name,
                    $ty::$b => $b_name,
                }
            }
        }

        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.pad(self.as_str())
            }
        }

        impl ::std::str::FromStr for $ty {
            type Err = $crate::hole::model::NameError;

            fn from_str(text: &str) -> Result<Self, Self::Err> {
                match text {
                    $a_name => Ok($ty::$a),
                    $b_name => Ok($ty::$b),
                    _ => Err($crate::hole::model::NameError {
                        given: text.to_owned(),
                        allowed: [$a_name, $b_name],
                    }),
                }
            }
        }
    };
}

pub(crate) use spelt;

/// Text that names none of a two-valued setting's values ([`RunDirection`],
/// [`super::ToolAxis`]); it says which are allowed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{given:?}: `{}` or `{}`", allowed[0], allowed[1])]
pub struct NameError {
    /// The text given.
    pub(crate) given: String,
    /// The names allowed.
    pub(crate) allowed: [&'static str; 2],
}

/// One trip of the sonde in the hole, its stations in the order they were taken.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Run {
    /// The run's id.
    pub id: String,
    /// In-run or out-run.
    pub direction: RunDirection,
    /// The stations in time order.
    pub stations: Vec<Station>,
    /// Covariance (deg², rows [inclination, azimuth]) of an error that is the same at every
    /// station of the run (e.g. an index-angle or misalignment error from calibration).
    pub systematic_covariance_deg2: Option<[[f64; 2]; 2]>,
}

/// One station: a survey at a measured depth, in hole angles.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Station {
    /// Measured depth, m.
    pub md_m: f64,
    /// Hole inclination, degrees (0 = vertically down, up to 180 for an up-hole).
    pub inclination_deg: f64,
    /// Hole azimuth, degrees clockwise from true North; `None` where it is undefined (a
    /// vertical station): the trajectory then carries the nearest defined azimuth.
    pub azimuth_deg: Option<f64>,
    /// Covariance of (hole inclination, hole azimuth), deg², rows [inclination, azimuth]: the
    /// whole error budget, random and systematic.
    pub covariance_deg2: [[f64; 2]; 2],
    /// The systematic part of that budget: the 1-sigma effect of each calibration term on
    /// (inclination, azimuth), degrees, term k the same error at every station surveyed with
    /// that calibration (so it cancels where two stations see it alike). Its outer products
    /// sum to the systematic covariance; the rest of `covariance_deg2` is random.
    pub systematic_deg: Vec<[f64; 2]>,
    /// Hole toolface (clockwise looking down-hole from the high side), degrees, if known.
    pub toolface_deg: Option<f64>,
    /// Taken on purpose at the depth of an earlier station of the run (a repeat station):
    /// compared with it, and not flagged as a duplicate depth.
    pub repeat: bool,
    /// The journal's `survey_id` of the record the station came from, if any.
    pub survey_id: Option<String>,
    /// When the station was taken (the record's `time_utc`, RFC 3339 UTC), if known.
    pub time_utc: Option<String>,
    /// What the QC checks look at.
    pub qc: StationQcInputs,
}

impl Station {
    /// 1-sigma of the hole inclination, degrees.
    pub fn sigma_inclination_deg(&self) -> f64 {
        self.covariance_deg2[0][0].max(0.0).sqrt()
    }

    /// 1-sigma of the hole azimuth, degrees.
    pub fn sigma_azimuth_deg(&self) -> f64 {
        self.covariance_deg2[1][1].max(0.0).sqrt()
    }

    /// The systematic covariance of (inclination, azimuth), deg².
    pub(crate) fn systematic_covariance_deg2(&self) -> [[f64; 2]; 2] {
        let mut c = [[0.0; 2]; 2];
        for s in &self.systematic_deg {
            for r in 0..2 {
                for k in 0..2 {
                    c[r][k] += s[r] * s[k];
                }
            }
        }
        c
    }

    /// The random covariance: the whole less the systematic part (variances kept ≥ 0, the
    /// correlation within what they allow).
    pub(crate) fn random_covariance_deg2(&self) -> [[f64; 2]; 2] {
        let sys = self.systematic_covariance_deg2();
        let v = [0, 1].map(|k| (self.covariance_deg2[k][k] - sys[k][k]).max(0.0));
        let bound = (v[0] * v[1]).sqrt();
        let c = (self.covariance_deg2[0][1] - sys[0][1]).clamp(-bound, bound);
        [[v[0], c], [c, v[1]]]
    }

    /// 1-sigma (random, systematic) of the inclination and of the azimuth, degrees.
    pub(crate) fn sigma_parts_deg(&self) -> [[f64; 2]; 2] {
        let (r, s) = (self.random_covariance_deg2(), self.systematic_covariance_deg2());
        [0, 1].map(|k| [r[k][k].sqrt(), s[k][k].max(0.0).sqrt()])
    }
}

/// A station's survey quality inputs (each `None` when the source does not carry it; the
/// check is then not made).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StationQcInputs {
    /// Weighted residual square sum S of the solve.
    pub s: Option<f64>,
    /// The S threshold the solve used (else the QC default).
    pub s_threshold: Option<f64>,
    /// Worst channel's sample scatter over its expected still value (stillness check).
    pub stillness_ratio: Option<f64>,
    /// The stillness limit on that ratio.
    pub stillness_limit: Option<f64>,
    /// The solver's estimated sensor biases and their sigmas.
    pub biases: Option<BiasEstimate>,
    /// Mean board temperature, °C.
    pub board_temperature_c: Option<f64>,
}

/// Estimated sensor biases of one survey with their 1-sigma.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BiasEstimate {
    /// Gyro bias, rad/s.
    pub gyro_rad_s: f64,
    /// Accelerometer x bias, m/s².
    pub accel_x_m_s2: f64,
    /// Accelerometer y bias, m/s².
    pub accel_y_m_s2: f64,
    /// 1-sigma of the gyro bias, rad/s.
    pub sigma_gyro_rad_s: f64,
    /// 1-sigma of the accelerometer x bias, m/s².
    pub sigma_accel_x_m_s2: f64,
    /// 1-sigma of the accelerometer y bias, m/s².
    pub sigma_accel_y_m_s2: f64,
}

impl BiasEstimate {
    /// The three (value, sigma) pairs with their check-name stem.
    pub(crate) fn channels(&self) -> [(&'static str, f64, f64); 3] {
        [
            ("gyro_bias", self.gyro_rad_s, self.sigma_gyro_rad_s),
            ("accel_x_bias", self.accel_x_m_s2, self.sigma_accel_x_m_s2),
            ("accel_y_bias", self.accel_y_m_s2, self.sigma_accel_y_m_s2),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hole::ToolAxis;

    #[test]
    fn run_direction_and_tool_axis_names_are_serdes_and_parse_back() {
        for d in [RunDirection::In, RunDirection::Out] {
            assert_eq!(serde_json::to_value(d).unwrap(), d.as_str());
            assert_eq!(d.as_str().parse::<RunDirection>(), Ok(d));
            assert_eq!(format!("{d:>4}"), format!("{:>4}", d.as_str()));
        }
        for a in [ToolAxis::UpHole, ToolAxis::DownHole] {
            assert_eq!(serde_json::to_value(a).unwrap(), a.as_str());
            assert_eq!(a.as_str().parse::<ToolAxis>(), Ok(a));
            assert_eq!(a.to_string(), a.as_str());
        }
        // The refusal names what was given and what is allowed (the CLI's message).
        let error = "sideways".parse::<ToolAxis>().unwrap_err();
        assert_eq!(error.to_string(), "\"sideways\": `up-hole` or `down-hole`");
        let error = "In".parse::<RunDirection>().unwrap_err();
        assert_eq!(error.to_string(), "\"In\": `in` or `out`");
    }
}
