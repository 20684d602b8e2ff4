//! The hole file of `ctl run start --hole-file FILE` and `hole --hole-file FILE`: a small TOML
//! text defining one hole (id, collar, tie-on, grid convergence, vertical-section azimuth,
//! operator / company / rig), parsed and checked into a [`Hole`] with every error naming the
//! origin, line and key. Pure: the caller reads the file.
//!
//! ```toml
//! id = "DDH-001"
//! grid_convergence_deg = 1.2            # optional
//! vertical_section_azimuth_deg = 45.0   # optional
//! operator = "Northern Gold"            # optional, each: for report headers
//! company = "Acme Drilling"
//! rig = "UDR-650 #3"
//! [collar]                              # optional: the collar on the map
//! easting_m = 512345.0
//! northing_m = 6712345.0
//! elevation_m = 312.0
//! [tie_on]                              # optional: default at the collar (MD 0), straight
//! md_m = 0.0                            # to each run's shallowest station
//! inclination_deg = 12.5                # hole angles
//! azimuth_deg = 48.0
//! north_m = 0.0                         # north_m/east_m/tvd_m from the collar, or
//! east_m = 0.0                          # easting_m/northing_m/elevation_m: the tie-on is
//! tvd_m = 0.0                           # then the collar (not with [collar])
//! ```

use serde::Deserialize;

use super::model::{Collar, Hole, Position, Site, TieOn};
use crate::readable::Readable;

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
    operator: Option<String>,
    #[serde(default)]
    company: Option<String>,
    #[serde(default)]
    rig: Option<String>,
    #[serde(default)]
    collar: Option<FileCollar>,
    #[serde(default)]
    tie_on: Option<FileTieOn>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileCollar {
    easting_m: f64,
    northing_m: f64,
    elevation_m: f64,
}

/// Longest operator, company or rig name accepted.
const MAX_NAME_CHARS: usize = 100;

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

/// What a hole id may hold, as the refusals say it.
const ALLOWED_IN_HOLE_ID: &str = "letters, digits, space and - _ . # only, starting with a \
                                  letter or digit, no trailing space, no \"..\"";

/// Why a hole id was refused (a hole file's `id`, `ctl run start --hole`, `hole --hole`, a
/// stations CSV's `run_id`): the reason after the key or field it is reported under. The id
/// is shown with `{:?}`, which escapes the invisible characters.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub(crate) enum HoleIdError {
    /// The id is empty.
    #[error("must not be empty")]
    Empty,
    /// More than [`MAX_HOLE_ID_CHARS`] characters.
    #[error("longer than {MAX_HOLE_ID_CHARS} characters")]
    TooLong,
    /// A character outside the allowed set (a control, format, separator, private-use or
    /// invisible character, `/`, markup, ...).
    #[error("{id:?} holds {character:?} (U+{code:04X}): {ALLOWED_IN_HOLE_ID}", code = u32::from(*character))]
    Disallowed {
        /// The id.
        id: String,
        /// The first character refused.
        character: char,
    },
    /// Allowed characters in a refused place: a leading non-alphanumeric, a trailing space
    /// or `..`.
    #[error("{0:?}: {ALLOWED_IN_HOLE_ID}")]
    Shape(String),
}

/// The punctuation a hole or run id may hold besides letters and digits (and space).
pub(crate) const HOLE_ID_PUNCTUATION: &str = "-_.#";

/// Checks a hole id (also a user-given run id): 1..=64 characters, each a letter or digit of
/// any script, a space or one of `-_.#`; it starts with a letter or digit, does not end with a
/// space and holds no `..`. So no control, format (bidirectional overrides, zero-width),
/// separator or private-use character can make two ids display alike, and no `/`, `..` or
/// markup reaches a file name or an export's header raw. Only new input is checked: ids already
/// in a journal are read as they are.
pub(crate) fn validate_hole_id(id: &str) -> Result<(), HoleIdError> {
    if id.is_empty() {
        return Err(HoleIdError::Empty);
    }
    if id.chars().count() > MAX_HOLE_ID_CHARS {
        return Err(HoleIdError::TooLong);
    }
    // A letter or digit of any script with its combining marks (a Devanagari virama, a Thai
    // vowel sign), minus the characters that display as nothing.
    let allowed = |c: char| {
        (unicode_ident::is_xid_continue(c) || c == ' ' || HOLE_ID_PUNCTUATION.contains(c))
            && !default_ignorable(c)
    };
    if let Some(character) = id.chars().find(|&c| !allowed(c)) {
        return Err(HoleIdError::Disallowed { id: id.to_owned(), character });
    }
    if !id.starts_with(char::is_alphanumeric) || id.ends_with(' ') || id.contains("..") {
        return Err(HoleIdError::Shape(id.to_owned()));
    }
    Ok(())
}

/// Unicode's Default_Ignorable_Code_Point (DerivedCoreProperties.txt): the characters a
/// renderer shows as nothing (zero-width, joiners, bidirectional controls, variation selectors,
/// fillers), some of them letters or marks by category.
fn default_ignorable(c: char) -> bool {
    matches!(
        u32::from(c),
        0x00AD
            | 0x034F
            | 0x061C
            | 0x115F..=0x1160
            | 0x17B4..=0x17B5
            | 0x180B..=0x180F
            | 0x200B..=0x200F
            | 0x202A..=0x202E
            | 0x2060..=0x206F
            | 0x3164
            | 0xFE00..=0xFE0F
            | 0xFEFF
            | 0xFFA0
            | 0xFFF0..=0xFFF8
            | 0x1BCA0..=0x1BCA3
            | 0x1D173..=0x1D17A
            | 0xE0000..=0xE0FFF
    )
}

/// Parses the hole file `text`; `origin` (usually its path) names it in errors.
///
/// A tie-on given as easting/northing/elevation is the collar: the origin of the hole's
/// displacements, on the map at those coordinates (its position is 0, 0, 0).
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
            let shown = Readable(value);
            Err(invalid(key, format!("{shown}° is outside {}..={}°", range.start(), range.end())))
        }
    };
    let length = |key: &str, value: f64| {
        if value.is_finite() && value.abs() <= MAX_LENGTH_M {
            Ok(value)
        } else {
            let shown = Readable(value);
            Err(invalid(key, format!("{shown} m is not a length within ±{MAX_LENGTH_M} m")))
        }
    };
    if let Some(g) = file.grid_convergence_deg {
        angle("grid_convergence_deg", g, -90.0..=90.0)?;
    }
    if let Some(v) = file.vertical_section_azimuth_deg {
        angle("vertical_section_azimuth_deg", v, 0.0..=360.0)?;
    }
    let mut collar = match &file.collar {
        None => None,
        Some(c) => Some(Collar {
            easting_m: length("collar.easting_m", c.easting_m)?,
            northing_m: length("collar.northing_m", c.northing_m)?,
            elevation_m: length("collar.elevation_m", c.elevation_m)?,
        }),
    };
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
                if collar.is_some() {
                    return Err(invalid(
                        "tie_on.easting_m",
                        "the tie-on in grid coordinates is the collar: give [collar] and the \
                         tie-on's north_m/east_m/tvd_m from it, or the tie-on's \
                         easting_m/northing_m/elevation_m alone"
                            .to_owned(),
                    ));
                }
                // The tie-on given on the map is the origin the displacements start from.
                collar = Some(Collar {
                    easting_m: checked("tie_on.easting_m", t.easting_m)?,
                    northing_m: checked("tie_on.northing_m", t.northing_m)?,
                    elevation_m: checked("tie_on.elevation_m", t.elevation_m)?,
                });
                Position::default()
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
    let name = |key: &str, value: Option<String>| match value {
        Some(v) if v.trim().is_empty() => Err(invalid(key, "must not be empty".to_owned())),
        Some(v) if v.chars().count() > MAX_NAME_CHARS => {
            Err(invalid(key, format!("longer than {MAX_NAME_CHARS} characters")))
        }
        Some(v) if v.chars().any(char::is_control) => {
            Err(invalid(key, format!("{v:?} holds a control character")))
        }
        other => Ok(other),
    };
    let site = Site {
        operator: name("operator", file.operator)?,
        company: name("company", file.company)?,
        rig: name("rig", file.rig)?,
    };
    Ok(Hole {
        id: file.id,
        tie_on,
        grid_convergence_deg: file.grid_convergence_deg,
        vertical_section_azimuth_deg: file.vertical_section_azimuth_deg,
        collar,
        site,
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

    /// A tie-on on the map is the collar (the origin, at those coordinates); a `[collar]`
    /// section places the origin with a tie-on given from it; site names are read.
    #[test]
    fn projected_coordinates_place_the_collar() {
        let text = "id = \"U-7\"\n[tie_on]\nmd_m = 0\ninclination_deg = 150\nazimuth_deg = 10\n\
                    easting_m = 500100.5\nnorthing_m = 7100200.25\nelevation_m = -350.0\n";
        let hole = parse_hole_file(text, "h.toml").unwrap();
        assert_eq!(hole.tie_on.unwrap().position, Position::default());
        let c = hole.collar.unwrap();
        assert_eq!((c.easting_m, c.northing_m, c.elevation_m), (500_100.5, 7_100_200.25, -350.0));
        let minimal = parse_hole_file("id = \"A\"\n", "h.toml").unwrap();
        assert_eq!((minimal.tie_on, minimal.collar), (None, None));
        let text = "id = \"A\"\noperator = \"Northern Gold\"\nrig = \"UDR #3\"\n[collar]\n\
                    easting_m = 512345\nnorthing_m = 6712345\nelevation_m = 312\n[tie_on]\n\
                    md_m = 120\ninclination_deg = 12\nazimuth_deg = 48\nnorth_m = 10\n\
                    east_m = -3\ntvd_m = 119\n";
        let hole = parse_hole_file(text, "h.toml").unwrap();
        assert_eq!(
            hole.collar,
            Some(Collar { easting_m: 512_345.0, northing_m: 6_712_345.0, elevation_m: 312.0 })
        );
        assert_eq!(
            hole.tie_on.unwrap().position,
            Position { north_m: 10.0, east_m: -3.0, tvd_m: 119.0 }
        );
        assert_eq!(hole.site.operator.as_deref(), Some("Northern Gold"));
        assert_eq!((hole.site.rig.as_deref(), hole.site.company), (Some("UDR #3"), None));
    }

    /// The collar's grid coordinates of a displacement: a closed form per quadrant of the
    /// convergence (grid North γ east of true North, so a true-north offset points γ west
    /// of grid North).
    #[test]
    fn grid_coordinates_turn_by_the_convergence() {
        let c = Collar { easting_m: 1000.0, northing_m: 2000.0, elevation_m: 300.0 };
        let north = Position { north_m: 100.0, east_m: 0.0, tvd_m: 50.0 };
        let p = c.locate(north, Some(30.0));
        // True north is 30° west of grid north: northing +100 cos 30°, easting −100 sin 30°.
        assert!((p.northing_m - (2000.0 + 100.0 * 30f64.to_radians().cos())).abs() < 1e-9);
        assert!((p.easting_m - 950.0).abs() < 1e-9);
        assert_eq!(p.elevation_m, 250.0);
        let east = Position { north_m: 0.0, east_m: 100.0, tvd_m: 0.0 };
        let p = c.locate(east, Some(30.0));
        assert!((p.northing_m - 2050.0).abs() < 1e-9, "{p:?}");
        assert!((p.easting_m - (1000.0 + 100.0 * 30f64.to_radians().cos())).abs() < 1e-9);
        let p = c.locate(east, None);
        assert_eq!((p.easting_m, p.northing_m), (1100.0, 2000.0));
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
            (
                "id = \"A\"\n[collar]\neasting_m = 1\nnorthing_m = 2\n",
                "missing field `elevation_m`",
            ),
            (
                "id = \"A\"\n[collar]\neasting_m = 1\nnorthing_m = 2\nelevation_m = inf\n",
                "h.toml:5: collar.elevation_m:",
            ),
            (
                "id = \"A\"\n[collar]\neasting_m = 1\nnorthing_m = 2\nelevation_m = 3\n\
                 [tie_on]\nmd_m = 0\ninclination_deg = 1\nazimuth_deg = 0\neasting_m = 2\n",
                "h.toml:10: tie_on.easting_m: the tie-on in grid coordinates is the collar",
            ),
            ("id = \"A\"\nrig = \"\"\n", "h.toml:2: rig: must not be empty"),
            ("id = \"A\"\noperator = \"a\\u0007b\"\n", "h.toml:2: operator:"),
        ];
        for (text, want) in cases {
            let error = parse_hole_file(text, "h.toml").expect_err(text).to_string();
            assert!(error.contains(want), "{text:?}: {error:?} lacks {want:?}");
        }
        let long = format!("id = \"{}\"\n", "x".repeat(65));
        assert!(parse_hole_file(&long, "h.toml").unwrap_err().to_string().contains("longer"));
    }

    #[test]
    fn look_alike_and_path_like_ids_are_refused() {
        for good in
            ["DDH-001", "U-7", "BH 4", "DDH_12.5#2", "Скв-12", "孔3", "ड्रिल-1", "Ñandú", "A"]
        {
            assert_eq!(validate_hole_id(good), Ok(()), "{good:?}");
        }
        let bad = [
            "DDH\u{202e}100",  // right-to-left override: displays as DDH001
            "DDH\u{200b}-001", // zero-width space
            "DDH\u{200d}-001", // zero-width joiner
            "DDH\u{feff}-001", // byte order mark
            "DDH\u{2066}-001", // left-to-right isolate
            "DDH\u{00ad}-001", // soft hyphen (Cf)
            "DDH\u{2028}-001", // line separator
            "DDH\u{2029}-001", // paragraph separator
            "DDH\u{e000}-001", // private use
            "DDH\u{0085}-001", // next line (Cc)
            "DDH\u{00a0}-001", // no-break space, a look-alike of space
            "DDH\u{fe0f}-001", // variation selector (a mark that displays as nothing)
            "DDH\u{3164}-001", // Hangul filler (a letter that displays as nothing)
            "DDH\u{034f}-001", // combining grapheme joiner
            "DDH\u{2062}-001", // invisible times
            "DDH\t001",
            "a/b",
            "../etc",
            "A..B",
            "<b>H</b>",
            "H&1",
            "H\"1",
            "H'1",
            " H",
            "H ",
            ".H",
            "#1",
            "-H",
        ];
        for id in bad {
            let error = validate_hole_id(id).expect_err(id).to_string();
            assert!(error.contains("letters, digits, space and - _ . # only"), "{id:?}: {error}");
            assert!(!error.contains(['\u{202e}', '\u{200b}', '\u{2028}']), "{error}");
        }
        let text = "id = \"DDH\u{202e}100\"\n";
        let error = parse_hole_file(text, "h.toml").unwrap_err().to_string();
        assert!(error.starts_with("h.toml:1: id: \"DDH\\u{202e}100\" holds"), "{error}");
    }

    proptest::proptest! {
        /// Any text is refused or accepted, never a panic.
        #[test]
        fn arbitrary_text_never_panics(text in "(?s).{0,200}") {
            let _ = parse_hole_file(&text, "h.toml");
        }
    }
}
