//! The calibration's whole content, as the fit makes it and the file stores
//! it: every number, with the reports and notes that explain it. The file
//! format around it (comments, versions, loading) is `io::calfile`; the
//! lookup tables built from it are `core::calibration`.
//!
//! The `id` is a hash of the content's canonical encoding (see
//! [`canonical_encoding`]), never of a serialiser's text, so that the same
//! content has the same id whatever library writes it.

use crate::core::balance::{BalanceVariant, DEFAULT_BALANCE_VARIANT};
use crate::core::efpf::{EllipsoidReport, PlaneReport};
use crate::core::periodic::Envelope;
use crate::core::tumble::AxisFit;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// The content's version. 8: the stand's shared errors as the fit found
/// them (`shared_errors_fitted`; written where they are declared).
/// 7: the held-out error past the last band
/// (`beyond_last_band`; written by every fit that measures it there).
/// 6: the tool-face harmonics' choice of axes
/// (`tumble.periodic.tool_axis` and the `cross_validation*_off_axis`
/// lists; written by every fit that keeps harmonics). 5: `stand_accuracy_deg` with the stand's shared
/// errors, four values (written only where they are declared, so that
/// every other file stays readable where format 4 is the newest known). 4: the stand's accuracy and each band's held-out
/// validation (`stand_accuracy_deg`, `bands[].validation`). 3: the optional `input` block (the sensor's unit,
/// for stand-free calibrations). 2: the id hashes the canonical encoding.
/// 1: the id hashed serde_yaml 0.9's text of the content (still read).
pub const FORMAT_VERSION: u32 = 4;

/// Format 1, whose id is the hash of a serialiser's text; still loaded.
pub const LEGACY_FORMAT_VERSION: u32 = 1;

/// Every version this tiltcal loads, newest first.
pub const READABLE_FORMAT_VERSIONS: [u32; 8] = [
    SHARED_FIT_FORMAT_VERSION,
    BEYOND_FORMAT_VERSION,
    TOOL_AXIS_FORMAT_VERSION,
    SHARED_ERRORS_FORMAT_VERSION,
    FORMAT_VERSION,
    3,
    2,
    LEGACY_FORMAT_VERSION,
];

/// The first version whose `stand_accuracy_deg` may hold the shared errors.
pub const SHARED_ERRORS_FORMAT_VERSION: u32 = 5;

/// The first version whose tool-face harmonics say which axes carry them.
pub const TOOL_AXIS_FORMAT_VERSION: u32 = 6;

/// The first version with `beyond_last_band`.
pub const BEYOND_FORMAT_VERSION: u32 = 7;

/// The first version with `shared_errors_fitted`.
pub const SHARED_FIT_FORMAT_VERSION: u32 = 8;

/// The first version with the `input` block.
pub const INPUT_FORMAT_VERSION: u32 = 3;

/// The first version with `stand_accuracy_deg` and `bands[].validation`.
pub const VALIDATION_FORMAT_VERSION: u32 = 4;

/// Tool-face blocks of 30° a band's stations are held out by, in turn.
pub const VALIDATION_FOLDS: usize = 12;

/// The candidates a band's validation scores, by the names the file uses.
pub mod candidate {
    pub const EFPF: &str = "efpf";
    pub const TUMBLE: &str = "tumble";
    pub const BALANCE: &str = "balance:all_stations";
    pub const ALL: [&str; 3] = [EFPF, TUMBLE, BALANCE];
}

/// One candidate's score on stations it did not see.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeldOutScore {
    /// One of `candidate::ALL`: `efpf`, `tumble` or `balance:all_stations`.
    pub candidate: String,
    /// Mean of the held-out angular residuals squared over their stated
    /// variance (sensor noise of the mean plus the stand's accuracy): about
    /// 1 where a candidate leaves nothing but the stated errors.
    pub score: f64,
    /// Held-out stations scored.
    pub stations: usize,
    /// The candidate's own error beyond the stated ones, 1σ along
    /// inclination and along tool face (g); the live sigmas add it. Absent
    /// in files written before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_g: Option<[f64; 2]>,
}

/// How a band's stages were chosen: by tool-face blocks held out in turn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValidationRecord {
    pub folds: usize,
    pub scores: Vec<HeldOutScore>,
    /// The stage the band uses: `efpf`, `tumble` or `balance`.
    pub chosen: String,
    /// Why, in a sentence.
    pub reason: String,
    /// The calibration's own error left at this band by the chosen stage,
    /// g (1σ per tangential axis), from the held-out residuals beyond the
    /// stated errors; 0 where none shows.
    pub calibration_sigma_g: f64,
}

impl ValidationRecord {
    /// One line: the stage chosen, each candidate's held-out score and the
    /// chosen stage's own error, as `fit`, the `~/refit` reply and the
    /// HTML report show it.
    pub fn summary(&self) -> String {
        if self.folds == 0 {
            return format!("chosen {}: {}", self.chosen, self.reason);
        }
        let scores: Vec<String> = self
            .scores
            .iter()
            .map(|s| format!("{} {:.3}", s.candidate, s.score))
            .collect();
        format!(
            "chosen {} (held out by {} tool-face blocks: {}; own error {:.2} µg)",
            self.chosen,
            self.folds,
            scores.join(", "),
            self.calibration_sigma_g * 1e6
        )
    }
}

/// What the calibration leaves past its last band, where the live path
/// extrapolates the series: the stations of the plan's rotations there,
/// held out by tool-face blocks in turn (the series fitted without each
/// block), scored per stage as the live path corrects them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeyondRecord {
    /// The last band's inclination, degrees: the stations lie past it.
    pub from_deg: f64,
    /// The stations' reference inclinations, degrees: least and greatest.
    pub inclinations_deg: [f64; 2],
    /// Tool-face blocks that held stations.
    pub folds: usize,
    /// Per stage (`efpf`, `tumble`, `balance:all_stations` where the
    /// calibration has cells), its held-out score and own error.
    pub scores: Vec<HeldOutScore>,
}

impl BeyondRecord {
    /// One line, as `fit`, the `~/refit` reply and the HTML report show it.
    pub fn summary(&self) -> String {
        let scores: Vec<String> = self
            .scores
            .iter()
            .map(|s| match s.sigma_g {
                Some([i, t]) => format!(
                    "{} {:.3} (own error {:.2}, {:.2} µg)",
                    s.candidate,
                    s.score,
                    i * 1e6,
                    t * 1e6
                ),
                None => format!("{} {:.3} (no own error measured)", s.candidate, s.score),
            })
            .collect();
        format!(
            "past the last band ({:.3}°): {} from {:.3}° to {:.3}° held out by {}: {}",
            self.from_deg,
            counted(self.scores.first().map_or(0, |s| s.stations), "station"),
            self.inclinations_deg[0],
            self.inclinations_deg[1],
            counted(self.folds, "tool-face block"),
            scores.join(", ")
        )
    }
}

/// `n` and the noun, plural but for one.
pub fn counted(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// What the sensor's numbers are and how they become g. Absent: m/s², and
/// |Ĝ| = 1 is standard gravity (a stand calibration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputRecord {
    /// The unit of the samples the calibration takes (e.g. `counts`).
    pub unit: String,
    /// `E = (x - zero) · g_per_unit` is what `global` is applied to.
    pub zero: [f64; 3],
    pub g_per_unit: f64,
    /// The local gravity that |Ĝ| = 1 stands for, m/s².
    pub gravity_mps2: f64,
    /// Fitted without references: EF only, no misalignment to the tool axes.
    pub reference_free: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlobalRecord {
    /// `Ĝ = matrix · (E - offset_g)`, rows.
    pub matrix: [[f64; 3]; 3],
    pub offset_g: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TumbleRecord {
    pub harmonics: usize,
    /// Nine series (L row-major, then m), each `[a0, a1, b1, a2, b2, ...]`.
    pub coefficients: Vec<Vec<f64>>,
    /// Each harmonic count tried by least squares with its held-out score
    /// (residual² over the stated variance), the mean of two: the series
    /// fitted to every station with a reference without one tool-face
    /// block, in turn, scored on the block; and the series without each
    /// interior band, scored on that band
    /// (files written before the series held out every station hold a
    /// leave-one-band-out score, and before format 4's validation a
    /// parameter-space error).
    pub cross_validation: Vec<(usize, f64)>,
    /// Band inclinations (degrees, ascending) and, per band, its own fit
    /// minus the series, times the weight the band's held-out blocks give
    /// its own fit, interpolated linearly (in `1 - cos I`) between bands.
    pub band_inclinations_deg: Vec<f64>,
    pub band_residuals: Vec<[f64; 9]>,
    /// The tool-face harmonics across inclination, where they validated
    /// (files before them have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub periodic: Option<PeriodicRecord>,
}

/// An `Option` whose key must be present (null allowed): serde would
/// otherwise read a missing key as null.
fn present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<usize>, D::Error> {
    Option::deserialize(d)
}

/// Tool-face harmonics across inclination (`core::periodic`), added to the
/// tumble correction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PeriodicRecord {
    /// Harmonics in I of the 2T and of the 3T series (null: left out; the
    /// key itself must be there).
    #[serde(deserialize_with = "present")]
    pub harmonics_2t: Option<usize>,
    #[serde(deserialize_with = "present")]
    pub harmonics_3t: Option<usize>,
    /// Twelve series, per axis x, y, z the cos 2T, sin 2T, cos 3T and
    /// sin 3T terms, each `[a0, a1, b1, ...]` in I (g; empty where left out).
    pub coefficients: Vec<Vec<f64>>,
    /// The held-out score (residual² over the stated variance, 30°
    /// tool-face blocks of every band held out in turn) of the tumble
    /// without harmonics.
    pub held_out_without: f64,
    /// Each pair of counts tried (2T, 3T) with its held-out score, free
    /// envelope.
    pub cross_validation: Vec<(Option<usize>, Option<usize>, f64)>,
    /// `free` (any series in I) or `vanishing` (the nT series times sinⁿ I:
    /// `core::periodic::Envelope`); absent in older files: free.
    #[serde(default, skip_serializing_if = "Envelope::is_free")]
    pub envelope: Envelope,
    /// The pairs tried with the vanishing envelope, as `cross_validation`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cross_validation_vanishing: Vec<(Option<usize>, Option<usize>, f64)>,
    /// `false` where the tool axis's (z) four series are held at zero (they
    /// are zeros in `coefficients`); absent: on every axis.
    #[serde(default = "on_every_axis", skip_serializing_if = "is_on_every_axis")]
    pub tool_axis: bool,
    /// The pairs tried with the tool axis's series held at zero, free and
    /// vanishing envelope, as `cross_validation` (from format 6).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cross_validation_off_axis: Vec<(Option<usize>, Option<usize>, f64)>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cross_validation_vanishing_off_axis: Vec<(Option<usize>, Option<usize>, f64)>,
}

fn on_every_axis() -> bool {
    true
}

fn is_on_every_axis(on: &bool) -> bool {
    *on
}

impl PeriodicRecord {
    /// Whether it holds what only format 6 may (`TOOL_AXIS_FORMAT_VERSION`).
    pub fn has_tool_axis_choice(&self) -> bool {
        !self.tool_axis
            || !self.cross_validation_off_axis.is_empty()
            || !self.cross_validation_vanishing_off_axis.is_empty()
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BandTumbleRecord {
    pub x: AxisFit,
    pub y: AxisFit,
    pub z: AxisFit,
    /// This band's own correction (L row-major, then m).
    pub correction: [f64; 9],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellRecord {
    /// `dS`, rows; absent when the cell could not be fitted.
    pub matrix: Option<[[f64; 3]; 3]>,
    /// Why the cell is absent.
    pub reason: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuadrantRecord {
    pub stations: usize,
    pub balance_positions_deg: Vec<f64>,
    pub three_point: CellRecord,
    pub all_stations: CellRecord,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageRms {
    pub efpf_g: f64,
    pub tumble_g: Option<f64>,
    pub three_point_g: Option<f64>,
    pub all_stations_g: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BandRecord {
    pub inclination_deg: f64,
    pub stations: usize,
    /// Absent when the band could not be fitted; see `notes`.
    pub tumble: Option<BandTumbleRecord>,
    pub quadrants: Vec<QuadrantRecord>,
    /// RMS of |G - G_ref| over the band's stations after each stage, g.
    pub stage_rms: StageRms,
    pub notes: Vec<String>,
    /// How the band's stage was chosen (format 4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation: Option<ValidationRecord>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Statistics {
    pub rows: usize,
    pub stations: usize,
    pub ellipsoid: EllipsoidReport,
    pub planes: Vec<PlaneReport>,
    pub notes: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationRecord {
    pub format_version: u32,
    pub id: String,
    pub created: String,
    pub input_hash: String,
    pub tool_serial: Option<String>,
    pub noise_sigma_g: f64,
    pub balance_variant: BalanceVariant,
    pub global: GlobalRecord,
    pub tumble: Option<TumbleRecord>,
    pub bands: Vec<BandRecord>,
    /// The held-out error past the last band (format 7); absent where too
    /// few stations lie there (the fit's notes say why), and in older
    /// files: the live sigmas there are then a conservative bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beyond_last_band: Option<BeyondRecord>,
    /// The stand's shared errors as the fit found them (format 8), where
    /// `stand_accuracy_deg` declares them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shared_errors_fitted: Option<SharedErrorsRecord>,
    pub statistics: Statistics,
    /// The sensor's unit; absent for m/s² (every stand calibration).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input: Option<InputRecord>,
    /// The stand's positioning accuracy the fit weighted the references by,
    /// 1σ degrees, inclination and tool face (format 4), followed by the
    /// shared offset and wobble where declared (`StandAccuracy`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stand_accuracy_deg: Option<Vec<f64>>,
    /// An ed25519 signature of the canonical content (what the id hashes);
    /// absent from unsigned files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signature: Option<SignatureRecord>,
}

/// The stand's shared errors as the fit found them (`stand_errors::fit`):
/// every reference was tilted by them before the stages were fitted, and
/// the live inclination sigmas carry what is left of them, their 1σ after
/// the fit, in place of the declared spread.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SharedErrorsRecord {
    pub stations: usize,
    /// The wobble `w cos(T + ψ)` as `[w cos ψ, w sin ψ]`, degrees.
    pub wobble_deg: [f64; 2],
    /// 1σ of one wobble component after the fit, degrees; 0 where no
    /// wobble was declared.
    pub wobble_sigma_deg: f64,
    /// Per commanded inclination, ascending: its common tilt offset and
    /// that offset's 1σ after the fit; empty where no offset was declared.
    pub offsets: Vec<OffsetRecord>,
}

/// One commanded inclination's common tilt offset, degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OffsetRecord {
    pub inclination_deg: f64,
    pub offset_deg: f64,
    pub sigma_deg: f64,
}

impl SharedErrorsRecord {
    /// One line for reports and the refit reply. A wobble of 1σ 0 was not
    /// declared; offsets all 0 and as wide as declared were none told
    /// from the sensor (too few commanded inclinations).
    pub fn summary(&self) -> String {
        let [c, s] = self.wobble_deg;
        let wobble = if self.wobble_sigma_deg > 0.0 {
            format!(
                "wobble {:.6}° at phase {:.1}° (1σ {:.6}° a component after the fit)",
                c.hypot(s),
                s.atan2(c).to_degrees().rem_euclid(360.0),
                self.wobble_sigma_deg
            )
        } else {
            "no wobble fitted (declared 1σ 0)".to_string()
        };
        let largest = self
            .offsets
            .iter()
            .map(|o| o.offset_deg.abs())
            .fold(0.0, f64::max);
        let sigma = self.offsets.iter().map(|o| o.sigma_deg).fold(0.0, f64::max);
        let offsets = match (self.offsets.len(), largest > 0.0) {
            (0, _) => "no offsets fitted (none declared)".to_string(),
            (n, false) => format!(
                "{n} offsets, none told from the sensor's change with inclination (1σ up to \
                 {sigma:.6}°, as declared)"
            ),
            (n, true) => format!("{n} offsets, largest {largest:.6}° (1σ up to {sigma:.6}°)"),
        };
        format!(
            "stand's shared errors fitted at {} stations: {wobble}; {offsets}",
            self.stations
        )
    }

    /// 1σ (rad) after the fit of the offset at `inclination_deg`, where
    /// one was fitted there.
    pub fn offset_sigma_at(&self, inclination_deg: f64) -> Option<f64> {
        let key = crate::core::stations::angle_key(inclination_deg.to_radians());
        self.offsets
            .iter()
            .find(|o| crate::core::stations::angle_key(o.inclination_deg.to_radians()) == key)
            .map(|o| o.sigma_deg.to_radians())
    }
}

/// Who signed a calibration and the signature, both hex.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignatureRecord {
    /// The signer's ed25519 public key, 32 bytes.
    pub public_key: String,
    /// The signature of the canonical content, 64 bytes.
    pub value: String,
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Hash of fit input rows, order included.
pub fn input_hash(values: impl Iterator<Item = f64>) -> String {
    let mut h = Sha256::new();
    for v in values {
        h.update(v.to_le_bytes());
    }
    hex(&h.finalize())
}

/// The canonical encoding of a content tree: what the id hashes and what a
/// signature signs. Each value is a tag byte and its payload:
///
/// - null `n`; true `t`; false `f`;
/// - a number `d` and its value as an IEEE 754 binary64, little-endian
///   (integers too: every integer of a calibration is exact in an f64);
/// - a string `s`, its length in bytes as a u64 little-endian, its UTF-8;
/// - a sequence `l`, its length as a u64 little-endian, then each item;
/// - a mapping `m`, its length as a u64 little-endian, then each entry as
///   its key (a string, encoded as above) and its value, in ascending
///   byte order of the keys.
///
/// So the encoding depends on the content alone: not on the order of keys,
/// the layout or the number formatting of any YAML writer.
pub fn canonical_encoding(value: &serde_yaml::Value) -> Vec<u8> {
    let mut out = Vec::new();
    encode_into(value, &mut out);
    out
}

fn encode_into(value: &serde_yaml::Value, out: &mut Vec<u8>) {
    use serde_yaml::Value;
    let len = |out: &mut Vec<u8>, n: usize| out.extend_from_slice(&(n as u64).to_le_bytes());
    match value {
        Value::Null => out.push(b'n'),
        Value::Bool(b) => out.push(if *b { b't' } else { b'f' }),
        Value::Number(n) => {
            out.push(b'd');
            out.extend_from_slice(&n.as_f64().unwrap_or(f64::NAN).to_le_bytes());
        }
        Value::String(s) => {
            out.push(b's');
            len(out, s.len());
            out.extend_from_slice(s.as_bytes());
        }
        Value::Sequence(items) => {
            out.push(b'l');
            len(out, items.len());
            for item in items {
                encode_into(item, out);
            }
        }
        Value::Mapping(map) => {
            let mut entries: Vec<(String, &Value)> = map
                .iter()
                .map(|(k, v)| (k.as_str().map(str::to_string).unwrap_or_default(), v))
                .collect();
            entries.sort_by(|a, b| a.0.as_bytes().cmp(b.0.as_bytes()));
            out.push(b'm');
            len(out, entries.len());
            for (k, v) in entries {
                encode_into(&Value::String(k), out);
                encode_into(v, out);
            }
        }
        Value::Tagged(t) => encode_into(&t.value, out),
    }
}

impl CalibrationRecord {
    /// The last band's inclination, degrees; `None` without bands.
    pub fn last_band_deg(&self) -> Option<f64> {
        self.bands
            .iter()
            .map(|b| b.inclination_deg)
            .reduce(f64::max)
    }

    /// A calibration that changes nothing (identity, no bias, no later
    /// stages): the corrector's start before a stand has been calibrated.
    pub fn identity(created: &str, noise_sigma_g: f64) -> Self {
        CalibrationRecord {
            format_version: FORMAT_VERSION,
            id: String::new(),
            created: created.to_string(),
            input_hash: String::new(),
            tool_serial: None,
            noise_sigma_g,
            balance_variant: DEFAULT_BALANCE_VARIANT,
            global: GlobalRecord {
                matrix: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                offset_g: [0.0; 3],
            },
            tumble: None,
            bands: vec![],
            beyond_last_band: None,
            shared_errors_fitted: None,
            statistics: Statistics {
                rows: 0,
                stations: 0,
                ellipsoid: EllipsoidReport {
                    stations: 0,
                    radius_rms_g: 0.0,
                    condition: 0.0,
                },
                planes: vec![],
                notes: vec!["identity: no calibration fitted yet".into()],
            },
            input: None,
            stand_accuracy_deg: None,
            signature: None,
        }
        .with_id()
    }

    /// The canonical encoding of everything but the id.
    pub fn canonical_content(&self) -> Vec<u8> {
        let mut tree = serde_yaml::to_value(self).expect("a calibration serialises");
        if let serde_yaml::Value::Mapping(map) = &mut tree {
            map.remove("id");
            map.remove("signature");
        }
        canonical_encoding(&tree)
    }

    /// The id this content should carry, by the rule of its format version.
    pub fn content_id(&self) -> String {
        if self.format_version == LEGACY_FORMAT_VERSION {
            return self.legacy_id();
        }
        hex(&Sha256::digest(self.canonical_content()))[..16].to_string()
    }

    /// Format 1's id: the hash of serde_yaml 0.9's text of the content with
    /// an empty id. Kept only to load the files written before format 2.
    fn legacy_id(&self) -> String {
        let mut unnamed = self.clone();
        unnamed.id = String::new();
        let text = serde_yaml::to_string(&unnamed).expect("a calibration serialises");
        hex(&Sha256::digest(text.as_bytes()))[..16].to_string()
    }

    pub fn with_id(mut self) -> Self {
        self.id = self.content_id();
        self
    }
}
