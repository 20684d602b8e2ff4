//! The hole file of `ctl run start --hole-file FILE`: a small TOML text defining one hole (id,
//! tie-on, grid convergence, vertical-section azimuth), parsed and checked into a [`Hole`]
//! with every error naming the origin, line and key. Pure: the caller reads the file.
//!
//! ```toml
//! id = "DDH-001"
//! grid_convergence_deg = 1.2            # optional
//! vertical_section_azimuth_deg = 45.0   # optional
//! [tie_on]                              # optional: default the first station at the origin
//! md_m = 0.0
//! inclination_deg = 12.5                # hole angles
//! azimuth_deg = 48.0
//! north_m = 0.0                         # north_m/east_m/tvd_m, or
//! east_m = 0.0                          # easting_m/northing_m/elevation_m (not both)
//! tvd_m = 0.0
//! ```

use serde::Deserialize;

use super::model::{Hole, Position, TieOn};

/// Longest hole id accepted (ids go into file names and CSV cells).
pub(crate) const MAX_HOLE_ID_CHARS: usize = 64;
/// Largest |measured depth| or |coordinate| accepted, m.
const MAX_LENGTH_M: f64 = 1e7;

/// Why a hole file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub(crate) enum HoleFileError {
    /// Not TOML, a wrong type or an unknown key.
    #[error("{origin}:{line}:{column}: {message}")]
    Syntax {
        /// The file.
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What the TOML reader said.
        message: String,
    },
    /// A value out of range or inconsistent.
    #[error("{origin}:{line}: {key}: {reason}")]
    Invalid {
        /// The file.
        origin: String,
        /// 1-based line of the key (1 if the key is missing).
        line: usize,
        /// The dotted key.
        key: String,
        /// What is wrong.
        reason: String,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileHole {
    id: String,
    #[serde(default)]
    grid_convergence_deg: Option<f64>,
    #[serde(default)]
    vertical_section_azimuth_deg: Option<f64>,
    #[serde(default)]
    tie_on: Option<FileTieOn>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileTieOn {
    md_m: f64,
    inclination_deg: f64,
    azimuth_deg: f64,
    north_m: Option<f64>,
    east_m: Option<f64>,
    tvd_m: Option<f64>,
    easting_m: Option<f64>,
    northing_m: Option<f64>,
    elevation_m: Option<f64>,
}

/// Why a hole id was refused (a hole file's `id`, `ctl run start --hole`): the reason after
/// the key or field it is reported under.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub(crate) enum HoleIdError {
    /// The id is empty.
    #[error("must not be empty")]
    Empty,
    /// More than [`MAX_HOLE_ID_CHARS`] characters.
    #[error("longer than {MAX_HOLE_ID_CHARS} characters")]
    TooLong,
    /// A control character, or a blank at either end.
    #[error("{0:?} has control characters or surrounding blanks")]
    Unprintable(String),
}

/// Checks a hole id: 1..=64 characters, no control characters, no surrounding blanks.
pub(crate) fn validate_hole_id(id: &str) -> Result<(), HoleIdError> {
    if id.is_empty() {
        return Err(HoleIdError::Empty);
    }
    if id.chars().count() > MAX_HOLE_ID_CHARS {
        return Err(HoleIdError::TooLong);
    }
    if id.chars().any(char::is_control) || id.trim() != id {
        return Err(HoleIdError::Unprintable(id.to_owned()));
    }
    Ok(())
}

/// Parses the hole file `text`; `origin` (usually its path) names it in errors.
///
/// Easting/northing/elevation place the tie-on at north = northing, east = easting,
/// TVD = −elevation: the trajectory's displacements are then added in that frame.
pub(crate) fn parse_hole_file(text: &str, origin: &str) -> Result<Hole, HoleFileError> {
    let file: FileHole = toml::from_str(text).map_err(|error| {
        let offset = error.span().map_or(0, |span| span.start).min(text.len());
        let before = text.get(..offset).unwrap_or("");
        let line_start = before.rfind('\n').map_or(0, |n| n + 1);
        HoleFileError::Syntax {
            origin: origin.to_owned(),
            line: before.matches('\n').count() + 1,
            column: before[line_start..].chars().count() + 1,
            message: error.message().trim_end().to_owned(),
        }
    })?;
    let invalid = |key: &str, reason: String| HoleFileError::Invalid {
        origin: origin.to_owned(),
        line: line_of_key(text, key),
        key: key.to_owned(),
        reason,
    };
    validate_hole_id(&file.id).map_err(|reason| invalid("id", reason.to_string()))?;
    let angle = |key: &str, value: f64, range: std::ops::RangeInclusive<f64>| {
        if value.is_finite() && range.contains(&value) {
            Ok(value)
        } else {
            Err(invalid(key, format!("{value}° is outside {}..={}°", range.start(), range.end())))
        }
    };
    let length = |key: &str, value: f64| {
        if value.is_finite() && value.abs() <= MAX_LENGTH_M {
            Ok(value)
        } else {
            Err(invalid(key, format!("{value} m is not a length within ±{MAX_LENGTH_M} m")))
        }
    };
    if let Some(g) = file.grid_convergence_deg {
        angle("grid_convergence_deg", g, -90.0..=90.0)?;
    }
    if let Some(v) = file.vertical_section_azimuth_deg {
        angle("vertical_section_azimuth_deg", v, 0.0..=360.0)?;
    }
    let tie_on = match file.tie_on {
        None => None,
        Some(t) => {
            let local = [t.north_m, t.east_m, t.tvd_m];
            let projected = [t.easting_m, t.northing_m, t.elevation_m];
            if local.iter().any(Option::is_some) && projected.iter().any(Option::is_some) {
                return Err(invalid(
                    "tie_on.easting_m",
                    "give north_m/east_m/tvd_m or easting_m/northing_m/elevation_m, not both"
                        .to_owned(),
                ));
            }
            let checked = |key: &str, value: Option<f64>| value.map_or(Ok(0.0), |v| length(key, v));
            let position = if projected.iter().any(Option::is_some) {
                Position {
                    north_m: checked("tie_on.northing_m", t.northing_m)?,
                    east_m: checked("tie_on.easting_m", t.easting_m)?,
                    tvd_m: -checked("tie_on.elevation_m", t.elevation_m)?,
                }
            } else {
                Position {
                    north_m: checked("tie_on.north_m", t.north_m)?,
                    east_m: checked("tie_on.east_m", t.east_m)?,
                    tvd_m: checked("tie_on.tvd_m", t.tvd_m)?,
                }
            };
            Some(TieOn {
                md_m: length("tie_on.md_m", t.md_m)?,
                inclination_deg: angle("tie_on.inclination_deg", t.inclination_deg, 0.0..=180.0)?,
                azimuth_deg: angle("tie_on.azimuth_deg", t.azimuth_deg, 0.0..=360.0)?,
                position,
            })
        }
    };
    Ok(Hole {
        id: file.id,
        tie_on,
        grid_convergence_deg: file.grid_convergence_deg,
        vertical_section_azimuth_deg: file.vertical_section_azimuth_deg,
    })
}

/// Line (1-based) of the dotted `key` (`section.name` or `name`): the first line assigning
/// `name` after the `[section]` header; 1 when the key is not written.
fn line_of_key(text: &str, key: &str) -> usize {
    let (section, name) = key.rsplit_once('.').unwrap_or(("", key));
    let mut current = String::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if let Some(header) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            current = header.trim().to_owned();
        } else if current == section
            && line.strip_prefix(name).is_some_and(|rest| rest.trim_start().starts_with('='))
        {
            return n + 1;
        }
    }
    1
}

#[cfg(test)]
mod tests {
    use super::*;

    const FULL: &str = "id = \"DDH-001\"\ngrid_convergence_deg = 1.2\n\
                        vertical_section_azimuth_deg = 45.0\n[tie_on]\nmd_m = 12.0\n\
                        inclination_deg = 12.5\nazimuth_deg = 48.0\nnorth_m = 10.2\n\
                        east_m = -3.1\ntvd_m = 11.9\n";

    #[test]
    fn a_full_file_reads_every_value() {
        let hole = parse_hole_file(FULL, "h.toml").unwrap();
        assert_eq!(hole.id, "DDH-001");
        assert_eq!(hole.grid_convergence_deg, Some(1.2));
        assert_eq!(hole.vertical_section_azimuth_deg, Some(45.0));
        let t = hole.tie_on.unwrap();
        assert_eq!((t.md_m, t.inclination_deg, t.azimuth_deg), (12.0, 12.5, 48.0));
        assert_eq!(t.position, Position { north_m: 10.2, east_m: -3.1, tvd_m: 11.9 });
    }

    #[test]
    fn projected_coordinates_become_north_east_and_depth_below() {
        let text = "id = \"U-7\"\n[tie_on]\nmd_m = 0\ninclination_deg = 150\nazimuth_deg = 10\n\
                    easting_m = 500100.5\nnorthing_m = 7100200.25\nelevation_m = -350.0\n";
        let hole = parse_hole_file(text, "h.toml").unwrap();
        let p = hole.tie_on.unwrap().position;
        assert_eq!((p.north_m, p.east_m, p.tvd_m), (7_100_200.25, 500_100.5, 350.0));
        let minimal = parse_hole_file("id = \"A\"\n", "h.toml").unwrap();
        assert_eq!(minimal.tie_on, None);
    }

    #[test]
    fn bad_files_name_the_line_and_key() {
        let cases: &[(&str, &str)] = &[
            ("id = \"\"\n", "h.toml:1: id: must not be empty"),
            ("id = \"A\"\ncolour = 3\n", "h.toml:2:"),
            ("id = 5\n", "h.toml:1:"),
            ("grid_convergence_deg = 1\n", "missing field `id`"),
            ("id = \"A\"\ngrid_convergence_deg = 120\n", "h.toml:2: grid_convergence_deg:"),
            (
                "id = \"A\"\n[tie_on]\nmd_m = 0\ninclination_deg = 181\nazimuth_deg = 0\n",
                "h.toml:4: tie_on.inclination_deg: 181° is outside 0..=180°",
            ),
            (
                "id = \"A\"\n[tie_on]\nmd_m = 0\ninclination_deg = 1\nazimuth_deg = 0\n\
                 north_m = 1\neasting_m = 2\n",
                "h.toml:7: tie_on.easting_m: give",
            ),
            (
                "id = \"A\"\n[tie_on]\nmd_m = nan\ninclination_deg = 1\nazimuth_deg = 0\n",
                "h.toml:3: tie_on.md_m:",
            ),
            ("id = \"A\"\n[tie_on]\nmd_m = 0\n", "missing field `inclination_deg`"),
            ("id = \"A\nB\"\n", "h.toml:2:3:"),
        ];
        for (text, want) in cases {
            let error = parse_hole_file(text, "h.toml").expect_err(text).to_string();
            assert!(error.contains(want), "{text:?}: {error:?} lacks {want:?}");
        }
        let long = format!("id = \"{}\"\n", "x".repeat(65));
        assert!(parse_hole_file(&long, "h.toml").unwrap_err().to_string().contains("longer"));
    }

    proptest::proptest! {
        /// Any text is refused or accepted, never a panic.
        #[test]
        fn arbitrary_text_never_panics(text in "(?s).{0,200}") {
            let _ = parse_hole_file(&text, "h.toml");
        }
    }
}
