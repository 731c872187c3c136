//! Generated terrain files, suites of them (manifests) and loading terrains from a path, a directory, a
//! glob or a manifest.
//!
//! # Generated files
//!
//! [`generate_file`] turns a generator of [`crate::generate`] ([`GeneratorKind`]: `moderate`,
//! `large-slope`, `flat`) and a seed into a [`TerrainFile`], with the authors' "null" initial condition
//! (formulation 4.2): centre of mass `(0, 0, 0.75)` at rest, zero angular momentum, left foot
//! `(0, 0.1, 0)` and right foot `(0, −0.1, 0)` on the flat initial patches, the left foot swinging first,
//! goal `(30, 0)`. The file's `generator` field records kind, seed and number of steps, and `tilts` the
//! kind and angle of every contact patch, so a file can be regenerated bit for bit. The large slope is
//! the 6th contact patch and the episode starts at rest on the flat initial patches, which departs from
//! the authors' CS2 (they start from round 12/13 of a CS1 rollout): see [`crate::generate`].
//!
//! # Manifests
//!
//! A suite (`terrains/cs1/manifest.json`, `terrains/cs2/manifest.json`) is a list of seeds for one
//! generator, split into training, validation and (sealed) test seeds:
//!
//! ```json
//! {"suite": "cs1", "kind": "moderate", "steps": 40, "cycles": 30,
//!  "train": [0, 1, 2], "validation": [4], "test": [3000, 3001],
//!  "files": {"validation": "validation/", "test": "test/"}}
//! ```
//!
//! * `suite`: the suite's name; terrain `S` of the suite is named `<suite>-seed-<S>`;
//! * `kind`, `steps`: the generator and the number of contact patches of every terrain;
//! * `cycles`: the number of planning cycles of an episode of the suite;
//! * `train`, `validation`, `test`: the seeds of the splits (disjoint, no repeats; `validation` may be
//!   absent). Choices (parameters, defaults, oracles) are made on training and validation terrains;
//!   the test split is evaluated only when they are frozen, so a bare manifest names its validation
//!   split, and the test split must be asked for by name (`#test`);
//! * `files` (optional): for a split, the directory (relative to the manifest) holding its terrains as
//!   files `<suite>-seed-<S>.json`; a split without one is regenerated from its seeds;
//! * `description` (optional) and any other field: informational.
//!
//! # Terrain specs
//!
//! [`load_terrains`] accepts a terrain file, a directory (its `*.json` files but `manifest.json`, sorted
//! by name), a glob with `*` and `?` in the file-name part (`terrains/cs1/test/cs1-seed-*.json`, sorted,
//! `manifest.json` skipped) or a manifest (a file named `manifest.json`, or any JSON object with a
//! `suite` field): its validation split (its test split if it has no validation split), or the split
//! named by a suffix `#train`, `#validation`, `#test` or `#all`.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::file::{
    GeneratorJson, StartFeetJson, StartJson, TerrainFile, TerrainFileError, TiltJson,
};
use crate::generate::{flat, large_slope_at, moderate, MovingTerrain, LARGE_SLOPE_INDEX};
use crate::Patch;

/// The centre of mass of the "null" initial condition (formulation 4.2).
pub const START_COM: [f64; 3] = [0.0, 0.0, 0.75];
/// The left foot of the "null" initial condition.
pub const START_FOOT_LEFT: [f64; 3] = [0.0, 0.1, 0.0];
/// The right foot of the "null" initial condition.
pub const START_FOOT_RIGHT: [f64; 3] = [0.0, -0.1, 0.0];
/// The goal `(x, y)` of every generated terrain (formulation 3.5).
pub const GOAL: [f64; 2] = [30.0, 0.0];

/// A terrain generator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GeneratorKind {
    /// [`crate::generate::moderate`]: CS1, every contact patch tilted by 0.08–0.2 rad.
    Moderate,
    /// [`crate::generate::large_slope`]: CS2, moderate with a 17–25° slope as the 6th contact patch.
    LargeSlope,
    /// [`crate::generate::flat`]: the same layout, every patch flat (the seed is not used).
    Flat,
}

impl GeneratorKind {
    /// All generators.
    pub const ALL: [GeneratorKind; 3] = [
        GeneratorKind::Moderate,
        GeneratorKind::LargeSlope,
        GeneratorKind::Flat,
    ];

    /// `"moderate"`, `"large-slope"` or `"flat"`.
    pub fn name(self) -> &'static str {
        match self {
            GeneratorKind::Moderate => "moderate",
            GeneratorKind::LargeSlope => "large-slope",
            GeneratorKind::Flat => "flat",
        }
    }

    /// The default number of contact patches: 40 for moderate and flat (30-cycle episodes with up to
    /// 4-step horizons need 33), 12 for large-slope (8-cycle episodes need 11).
    pub fn default_steps(self) -> usize {
        match self {
            GeneratorKind::Moderate | GeneratorKind::Flat => 40,
            GeneratorKind::LargeSlope => 12,
        }
    }

    /// The fewest contact patches the generator makes sense with: 6 for large-slope (the slope is patch
    /// 5), else 1.
    pub fn min_steps(self) -> usize {
        match self {
            GeneratorKind::LargeSlope => LARGE_SLOPE_INDEX + 1,
            _ => 1,
        }
    }

    /// The generated terrain.
    pub fn terrain(self, seed: u64, steps: usize) -> MovingTerrain {
        self.terrain_with_draw(seed, steps, 0)
    }

    /// The generated terrain with the large slope of draw `slope_draw` of the seed
    /// ([`crate::generate::large_slope_at`]); other generators have no slope and ignore it.
    pub fn terrain_with_draw(self, seed: u64, steps: usize, slope_draw: usize) -> MovingTerrain {
        match self {
            GeneratorKind::Moderate => moderate(seed, steps),
            GeneratorKind::LargeSlope => large_slope_at(seed, steps, slope_draw),
            GeneratorKind::Flat => flat(steps),
        }
    }
}

impl fmt::Display for GeneratorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for GeneratorKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        GeneratorKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                format!("unknown terrain kind '{s}': expected moderate, large-slope or flat")
            })
    }
}

fn vecs(p: &Patch) -> Vec<Vec<f64>> {
    p.vertices_array().iter().map(|v| v.to_vec()).collect()
}

/// The terrain file of generator `kind`, `seed` and `steps` contact patches, starting from the "null"
/// initial condition (module docs). Named `moderate-seed-<S>`, `large-slope-seed-<S>` or `flat`;
/// deterministic, bit for bit, per `(kind, seed, steps)`. A large-slope terrain with `steps <= 5` has no
/// slope (see [`GeneratorKind::min_steps`]); with `steps == 0` the file does not validate.
pub fn generate_file(kind: GeneratorKind, seed: u64, steps: usize) -> TerrainFile {
    generate_file_with_draw(kind, seed, steps, 0)
}

/// [`generate_file`] with the large slope of draw `slope_draw` ([`GeneratorKind::terrain_with_draw`]);
/// the draw is recorded in the file's `generator.slope_draw` when it is not 0 (or the kind has no slope).
pub fn generate_file_with_draw(
    kind: GeneratorKind,
    seed: u64,
    steps: usize,
    slope_draw: usize,
) -> TerrainFile {
    let slope_draw = if kind == GeneratorKind::LargeSlope {
        slope_draw
    } else {
        0
    };
    let t = kind.terrain_with_draw(seed, steps, slope_draw);
    let name = match kind {
        GeneratorKind::Flat => "flat".to_string(),
        _ => format!("{kind}-seed-{seed}"),
    };
    TerrainFile {
        name,
        description: None,
        start: StartJson {
            left_patch: vecs(&t.left_start),
            right_patch: vecs(&t.right_start),
            feet: StartFeetJson {
                left: START_FOOT_LEFT.to_vec(),
                right: START_FOOT_RIGHT.to_vec(),
            },
            com: START_COM.to_vec(),
            com_vel: Some(vec![0.0; 3]),
            ang_mom: Some(vec![0.0; 3]),
            swing: "left".to_string(),
        },
        patches: t.patches.iter().map(vecs).collect(),
        goal: GOAL.to_vec(),
        generator: Some(GeneratorJson {
            kind: kind.name().to_string(),
            seed,
            steps,
            slope_draw: (slope_draw > 0).then_some(slope_draw),
        }),
        tilts: Some(
            t.kinds
                .iter()
                .zip(&t.angles)
                .map(|(&k, &angle)| TiltJson {
                    kind: TiltJson::kind_name(k).to_string(),
                    angle,
                })
                .collect(),
        ),
    }
}

/// A split of a suite.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Split {
    /// The training seeds.
    Train,
    /// The validation seeds: where choices are made beside the training seeds.
    Validation,
    /// The sealed test seeds: evaluated once the choices are frozen.
    Test,
    /// Training, validation, then test seeds.
    All,
}

impl Split {
    /// The splits a manifest holds, in order.
    pub const PARTS: [Split; 3] = [Split::Train, Split::Validation, Split::Test];

    /// `"train"`, `"validation"`, `"test"` or `"all"`.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
            Split::All => "all",
        }
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "train" => Ok(Split::Train),
            "validation" | "val" => Ok(Split::Validation),
            "test" => Ok(Split::Test),
            "all" => Ok(Split::All),
            _ => Err(format!(
                "unknown split '{s}': expected train, validation, test or all"
            )),
        }
    }
}

/// Where the terrains of a split are stored, relative to the manifest.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ManifestFiles {
    /// Directory of the training terrains.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train: Option<String>,
    /// Directory of the validation terrains.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation: Option<String>,
    /// Directory of the test terrains.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test: Option<String>,
}

/// Seeds of a suite on which the ground truth fails ([`Manifest::ground_truth_fails`]).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundTruthFails {
    /// Seeds, of either split.
    pub seeds: Vec<u64>,
    /// The command whose run showed it (and where its figures are documented).
    pub command: String,
}

/// A suite of generated terrains (module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The suite's name (`cs1`, `cs2`).
    pub suite: String,
    /// The generator: `"moderate"`, `"large-slope"` or `"flat"`.
    pub kind: String,
    /// Contact patches per terrain.
    pub steps: usize,
    /// Planning cycles per episode.
    pub cycles: usize,
    /// Training seeds.
    pub train: Vec<u64>,
    /// Validation seeds (none in older manifests).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub validation: Vec<u64>,
    /// Sealed test seeds.
    pub test: Vec<u64>,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Directories of stored splits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub files: Option<ManifestFiles>,
    /// Large-slope suites: the slope draw of each seed whose first draw is not used (seed → draw,
    /// [`crate::generate::large_slope_at`]); seeds not listed use draw 0.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub slope_draws: std::collections::BTreeMap<u64, usize>,
    /// The seeds on which the ground truth (the long horizon, n = 4) fails, and the run that
    /// showed it. The paper evaluates only terrains with a successful ground-truth rollout
    /// (its CS2 episodes start from stored rollouts, and only fully successful ones are kept);
    /// evaluations report their statistics over the rest as well, as the paper's population.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_truth_fails: Option<GroundTruthFails>,
    /// The directory the manifest was read from (not in the file); `files` are relative to it.
    #[serde(skip)]
    pub dir: Option<PathBuf>,
}

impl Manifest {
    /// Parses and checks a manifest (`dir` unset).
    pub fn from_json(text: &str) -> Result<Manifest, TerrainFileError> {
        let m: Manifest = serde_json::from_str(text)
            .map_err(|e| TerrainFileError::new("manifest", format!("not a valid manifest: {e}")))?;
        m.check()?;
        Ok(m)
    }

    /// Reads and checks a manifest; errors name the path.
    pub fn read(path: &Path) -> Result<Manifest, TerrainFileError> {
        let label = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| TerrainFileError::new("file", format!("cannot read {label}: {e}")))?;
        let mut m = Manifest::from_json(&text).map_err(|e| e.in_source(&label))?;
        m.dir = Some(
            path.parent()
                .map(Path::to_path_buf)
                .unwrap_or_else(|| PathBuf::from(".")),
        );
        Ok(m)
    }

    /// The manifest as indented JSON (seed lists on one line), no final newline.
    pub fn to_json_pretty(&self) -> String {
        let pretty = serde_json::to_string_pretty(self).unwrap_or_default();
        crate::file::compact_number_arrays(&pretty)
    }

    /// Checks the manifest: known kind, a non-empty file-name-safe suite name, `steps` at least the
    /// generator's minimum and at least `cycles`, `cycles > 0`, no seed twice.
    pub fn check(&self) -> Result<(), TerrainFileError> {
        if self.suite.is_empty()
            || !self
                .suite
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(TerrainFileError::new(
                "suite",
                format!(
                    "\"{}\" is not a suite name (letters, digits, '-' and '_' only)",
                    self.suite
                ),
            ));
        }
        let kind = self.generator_kind()?;
        if self.cycles == 0 {
            return Err(TerrainFileError::new("cycles", "must be at least 1"));
        }
        let min = kind.min_steps().max(self.cycles);
        if self.steps < min {
            return Err(TerrainFileError::new(
                "steps",
                format!(
                    "is {}, but {kind} terrains for {}-cycle episodes need at least {min}",
                    self.steps, self.cycles
                ),
            ));
        }
        let mut seen = std::collections::HashSet::new();
        for split in Split::PARTS {
            for s in self.split_seeds(split) {
                if !seen.insert(*s) {
                    return Err(TerrainFileError::new(
                        split.name(),
                        format!("seed {s} is listed twice (the splits must be disjoint)"),
                    ));
                }
            }
        }
        if !self.slope_draws.is_empty() && kind != GeneratorKind::LargeSlope {
            return Err(TerrainFileError::new(
                "slope_draws",
                format!("only large-slope suites have slope draws, this one is {kind}"),
            ));
        }
        if let Some(s) = self.slope_draws.keys().find(|s| !seen.contains(*s)) {
            return Err(TerrainFileError::new(
                "slope_draws",
                format!("seed {s} is in neither split"),
            ));
        }
        if let Some(g) = &self.ground_truth_fails {
            if let Some(s) = g.seeds.iter().find(|s| !seen.contains(*s)) {
                return Err(TerrainFileError::new(
                    "ground_truth_fails",
                    format!("seed {s} is in neither split"),
                ));
            }
        }
        Ok(())
    }

    /// The generator of the suite.
    pub fn generator_kind(&self) -> Result<GeneratorKind, TerrainFileError> {
        self.kind
            .parse()
            .map_err(|e: String| TerrainFileError::new("kind", e))
    }

    fn split_seeds(&self, split: Split) -> &[u64] {
        match split {
            Split::Train => &self.train,
            Split::Validation => &self.validation,
            Split::Test => &self.test,
            Split::All => &[],
        }
    }

    /// The seeds of a split (`All`: training, validation, then test seeds).
    pub fn seeds(&self, split: Split) -> Vec<u64> {
        match split {
            Split::All => Split::PARTS
                .iter()
                .flat_map(|&p| self.split_seeds(p).iter().copied())
                .collect(),
            part => self.split_seeds(part).to_vec(),
        }
    }

    /// The split a bare manifest names: validation, or test if the suite has no validation split.
    pub fn default_split(&self) -> Split {
        if self.validation.is_empty() {
            Split::Test
        } else {
            Split::Validation
        }
    }

    /// `<suite>-seed-<S>`.
    pub fn terrain_name(&self, seed: u64) -> String {
        format!("{}-seed-{seed}", self.suite)
    }

    /// Terrain `seed` of the suite, generated: [`generate_file`] named [`Manifest::terrain_name`].
    pub fn generate(&self, seed: u64) -> Result<TerrainFile, TerrainFileError> {
        let draw = self.slope_draws.get(&seed).copied().unwrap_or(0);
        let mut f = generate_file_with_draw(self.generator_kind()?, seed, self.steps, draw);
        f.name = self.terrain_name(seed);
        Ok(f)
    }

    /// Where terrain `seed` of split `split` (not `All`) is stored, if the manifest was read from a file
    /// and names a directory for that split.
    pub fn stored_path(&self, split: Split, seed: u64) -> Option<PathBuf> {
        let files = self.files.as_ref()?;
        let sub = match split {
            Split::Train => files.train.as_ref()?,
            Split::Validation => files.validation.as_ref()?,
            Split::Test => files.test.as_ref()?,
            Split::All => return None,
        };
        Some(
            self.dir
                .as_ref()?
                .join(sub)
                .join(format!("{}.json", self.terrain_name(seed))),
        )
    }

    /// The terrains of a split with where each came from (its file, or `generated`): stored splits are
    /// read from their files (which must exist), the others generated from their seeds.
    pub fn sources(&self, split: Split) -> Result<Vec<(String, TerrainFile)>, TerrainFileError> {
        let parts: &[Split] = match split {
            Split::All => &Split::PARTS,
            Split::Train => &[Split::Train],
            Split::Validation => &[Split::Validation],
            Split::Test => &[Split::Test],
        };
        let mut out = Vec::new();
        for &part in parts {
            for seed in self.seeds(part) {
                match self.stored_path(part, seed) {
                    Some(path) => {
                        let label = path.display().to_string();
                        if !path.is_file() {
                            return Err(TerrainFileError::new(
                                format!("{}: {part}", self.suite),
                                format!(
                                    "seed {seed}: {label} is missing (lgrhp terrain suite MANIFEST --split {part} --out DIR writes it)"
                                ),
                            ));
                        }
                        let f = TerrainFile::read(&path).map_err(|e| e.in_source(&label))?;
                        out.push((label, f));
                    }
                    None => out.push((
                        format!("{}#{part}:{}", self.suite, self.terrain_name(seed)),
                        self.generate(seed)?,
                    )),
                }
            }
        }
        Ok(out)
    }

    /// The terrains of a split (see [`Manifest::sources`]).
    pub fn terrains(&self, split: Split) -> Result<Vec<TerrainFile>, TerrainFileError> {
        Ok(self.sources(split)?.into_iter().map(|(_, f)| f).collect())
    }
}

/// One thing a terrain spec names: a terrain file, or a split of a manifest.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SpecItem {
    /// A terrain file.
    File(PathBuf),
    /// A split of the manifest at this path (`None`: the manifest's [`Manifest::default_split`]).
    Manifest(PathBuf, Option<Split>),
}

/// `*` matches any run of characters, `?` one character.
fn glob_match(pattern: &[char], name: &[char]) -> bool {
    let (mut p, mut n) = (0, 0);
    let mut star: Option<(usize, usize)> = None;
    while n < name.len() {
        if p < pattern.len() && (pattern[p] == '?' || pattern[p] == name[n]) {
            p += 1;
            n += 1;
        } else if p < pattern.len() && pattern[p] == '*' {
            star = Some((p, n));
            p += 1;
        } else if let Some((sp, sn)) = star {
            p = sp + 1;
            n = sn + 1;
            star = Some((sp, sn + 1));
        } else {
            return false;
        }
    }
    pattern[p..].iter().all(|&c| c == '*')
}

/// Whether `name` matches the glob `pattern` (`*`: any run of characters, `?`: one character).
pub fn glob_matches(pattern: &str, name: &str) -> bool {
    let p: Vec<char> = pattern.chars().collect();
    let n: Vec<char> = name.chars().collect();
    glob_match(&p, &n)
}

/// The files of `dir` whose names satisfy `keep`, but `manifest.json`, sorted by name.
fn list_dir(
    dir: &Path,
    keep: &dyn Fn(&str) -> bool,
    spec: &str,
) -> Result<Vec<PathBuf>, TerrainFileError> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        TerrainFileError::new("file", format!("cannot list {}: {e}", dir.display()))
    })?;
    let mut names = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| {
            TerrainFileError::new("file", format!("cannot list {}: {e}", dir.display()))
        })?;
        let Some(name) = entry.file_name().to_str().map(str::to_string) else {
            continue;
        };
        if name != "manifest.json" && keep(&name) && entry.path().is_file() {
            names.push(name);
        }
    }
    names.sort();
    if names.is_empty() {
        let hint = if dir.join("manifest.json").is_file() {
            format!(
                " (it has a manifest: use {} for its validation split)",
                dir.join("manifest.json").display()
            )
        } else {
            String::new()
        };
        return Err(TerrainFileError::new(
            spec,
            format!("no terrain files match{hint}"),
        ));
    }
    Ok(names.into_iter().map(|n| dir.join(n)).collect())
}

/// Whether `path` is a manifest: named `manifest.json`, or a JSON object with a `suite` field.
fn is_manifest(path: &Path) -> bool {
    if path.file_name().and_then(|n| n.to_str()) == Some("manifest.json") {
        return true;
    }
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|v| v.get("suite").is_some())
}

/// What a terrain spec names (module docs): terrain files, or one split of a manifest. Errors name the
/// spec.
pub fn resolve_spec(spec: &str) -> Result<Vec<SpecItem>, TerrainFileError> {
    if spec.is_empty() {
        return Err(TerrainFileError::new(
            "terrain",
            "empty terrain spec: give a file, a directory, a glob or a manifest",
        ));
    }
    let (path, split) = match spec.rsplit_once('#') {
        Some((p, s)) if !Path::new(spec).exists() => {
            let split = s
                .parse::<Split>()
                .map_err(|e| TerrainFileError::new(spec, e))?;
            (p, Some(split))
        }
        _ => (spec, None),
    };
    let p = Path::new(path);
    if let Some(split) = split {
        if !p.is_file() {
            return Err(TerrainFileError::new(
                spec,
                format!("no manifest {path} (a #{split} suffix needs a manifest file)"),
            ));
        }
        return Ok(vec![SpecItem::Manifest(p.to_path_buf(), Some(split))]);
    }
    if p.is_dir() {
        let files = list_dir(p, &|n| n.ends_with(".json"), spec)?;
        return Ok(files.into_iter().map(SpecItem::File).collect());
    }
    let file_name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if file_name.contains('*') || file_name.contains('?') {
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let dir_text = dir.to_string_lossy();
        if dir_text.contains('*') || dir_text.contains('?') {
            return Err(TerrainFileError::new(
                spec,
                "wildcards are allowed only in the file-name part of a glob",
            ));
        }
        if !dir.is_dir() {
            return Err(TerrainFileError::new(
                spec,
                format!("no directory {}", dir.display()),
            ));
        }
        let pattern = file_name.to_string();
        let files = list_dir(dir, &|n| glob_matches(&pattern, n), spec)?;
        return Ok(files.into_iter().map(SpecItem::File).collect());
    }
    if !p.exists() {
        return Err(TerrainFileError::new(
            "file",
            format!("cannot read {spec}: no such file or directory"),
        ));
    }
    if is_manifest(p) {
        return Ok(vec![SpecItem::Manifest(p.to_path_buf(), None)]);
    }
    Ok(vec![SpecItem::File(p.to_path_buf())])
}

/// Loads the terrains a spec names (module docs): a terrain file, a directory, a glob, or a manifest
/// (`MANIFEST`, `MANIFEST#train`, `#validation`, `#test`, `#all`; by default the validation split, or
/// the test split of a manifest without one). Each comes with its source
/// (its path, or `<suite>#<split>:<name>` for a generated one). The files are parsed, not validated.
/// Errors start with the file they are about.
pub fn load_terrains(spec: &str) -> Result<Vec<(String, TerrainFile)>, TerrainFileError> {
    let mut out = Vec::new();
    for item in resolve_spec(spec)? {
        match item {
            SpecItem::File(path) => {
                let label = path.display().to_string();
                let f = TerrainFile::read(&path).map_err(|e| {
                    if e.field == "file" {
                        e
                    } else {
                        e.in_source(&label)
                    }
                })?;
                out.push((label, f));
            }
            SpecItem::Manifest(path, split) => {
                let m = Manifest::read(&path)?;
                let split = split.unwrap_or_else(|| m.default_split());
                out.extend(m.sources(split)?);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glob() {
        assert!(glob_matches("*.json", "a.json"));
        assert!(glob_matches("cs1-seed-*.json", "cs1-seed-12.json"));
        assert!(!glob_matches("cs1-seed-*.json", "cs2-seed-12.json"));
        assert!(glob_matches("a?c", "abc"));
        assert!(!glob_matches("a?c", "ac"));
        assert!(glob_matches("*", ""));
        assert!(glob_matches("*a*b*", "xxaxxbxx"));
        assert!(!glob_matches("*a*b", "xxaxxbxxc"));
        assert!(glob_matches("**.json", ".json"));
        assert!(!glob_matches("x.json", "y.json"));
    }

    #[test]
    fn kinds_and_splits_parse() {
        for k in GeneratorKind::ALL {
            assert_eq!(k.name().parse::<GeneratorKind>(), Ok(k));
        }
        assert!("steep".parse::<GeneratorKind>().is_err());
        for s in [Split::Train, Split::Validation, Split::Test, Split::All] {
            assert_eq!(s.name().parse::<Split>(), Ok(s));
        }
        assert_eq!("val".parse::<Split>(), Ok(Split::Validation));
        assert!("dev".parse::<Split>().is_err());
    }
}
