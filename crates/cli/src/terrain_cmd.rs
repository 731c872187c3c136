//! `lgrhp terrain`: generate terrain files, validate them, and write the terrains of a suite.

use std::path::PathBuf;

use clap::{Args, Subcommand};
use lgrhp_ocp::robot::KinematicModel;
use lgrhp_ocp::stance::{
    first_possible_slope_draw, terrain_stances, worst_stance, StepStance, MAX_SLOPE_DRAWS,
};
use lgrhp_terrain::file::{Terrain, TerrainFile, TerrainFileError};
use lgrhp_terrain::suite::generate_file_with_draw;
use lgrhp_terrain::suite::{resolve_spec, SpecItem};
use lgrhp_terrain::{GeneratorKind, Manifest, Split};

/// Terrain files: generate, validate, check their stances, write a suite's terrains.
///
/// The format: schemas/terrain.schema.json, terrains/README.md. Exit status: 0 on success, 2
/// for bad input or an invalid terrain (one 'lgrhp: ...' line each).
#[derive(Args)]
pub struct TerrainArgs {
    #[command(subcommand)]
    command: Option<TerrainCmd>,
}

#[derive(Subcommand)]
enum TerrainCmd {
    Generate(GenerateArgs),
    Validate(SpecsArgs),
    Stances(StancesArgs),
    Suite(SuiteArgs),
}

/// Generate a terrain file (stdout without --out).
///
/// large-slope takes the seed's first slope draw whose every step has a double support (see
/// `terrain stances`); --slope-draw D forces draw D.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
struct GenerateArgs {
    /// The generator.
    #[arg(long, value_name = "moderate|large-slope|flat", value_parser = kind)]
    kind: GeneratorKind,
    /// The generator's seed; needed but for flat.
    #[arg(long, value_name = "S", value_parser = seed)]
    seed: Option<u64>,
    /// Contact patches (default 40 moderate and flat, 12 large-slope).
    #[arg(long, value_name = "N", value_parser = steps)]
    steps: Option<usize>,
    /// The terrain's name (default: from the kind and seed).
    #[arg(long)]
    name: Option<String>,
    /// The terrain's description.
    #[arg(long, value_name = "TEXT")]
    description: Option<String>,
    /// Write the terrain there.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// large-slope only: the slope draw to take (0: the seed's first draw, crossable or not).
    #[arg(long, value_name = "D", value_parser = slope_draw)]
    slope_draw: Option<usize>,
}

/// Check terrain files: one line per terrain.
#[derive(Args)]
struct SpecsArgs {
    /// A file, a directory, a glob ('dir/cs1-*.json') or a manifest (its validation split, or
    /// MANIFEST#train|#validation|#test|#all).
    #[arg(value_name = "TERRAIN")]
    specs: Vec<String>,
}

/// Can each step be taken at all? The largest-margin double support of every step.
///
/// Both feet's CoM polytopes and height rows, reachability both ways, feet inside their patches
/// (an LP): one line per terrain with its least margin, or IMPOSSIBLE and the step with no double
/// support. Exit 1 if some terrain has such a step.
#[derive(Args)]
struct StancesArgs {
    #[command(flatten)]
    terrains: SpecsArgs,
    /// Print every step.
    #[arg(long)]
    each: bool,
}

/// Regenerate the terrains of a suite from their seeds into --out.
#[derive(Args)]
struct SuiteArgs {
    /// The suite's manifest.
    #[arg(value_name = "MANIFEST")]
    manifest: PathBuf,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The split to write: train, validation, test or all.
    #[arg(long, default_value = "all", value_parser = split)]
    split: Split,
}

fn kind(v: &str) -> Result<GeneratorKind, String> {
    v.parse()
}

fn split(v: &str) -> Result<Split, String> {
    v.parse()
}

fn seed(v: &str) -> Result<u64, String> {
    v.parse()
        .map_err(|_| format!("needs a non-negative integer, got '{v}'"))
}

fn steps(v: &str) -> Result<usize, String> {
    v.parse()
        .map_err(|_| format!("needs a positive integer, got '{v}'"))
}

fn slope_draw(v: &str) -> Result<usize, String> {
    v.parse()
        .map_err(|_| format!("needs a non-negative integer, got '{v}'"))
}

/// Runs `lgrhp terrain ...`. Diagnostics that are not the final error are printed on stderr here;
/// the final error is returned as one line.
pub fn run(a: TerrainArgs) -> Result<(), String> {
    match a.command {
        Some(TerrainCmd::Generate(g)) => generate(&g),
        Some(TerrainCmd::Validate(v)) => validate(&v),
        Some(TerrainCmd::Stances(s)) => stances(&s),
        Some(TerrainCmd::Suite(s)) => suite(&s),
        None => Err(
            "terrain needs a command: generate, validate, stances or suite (see lgrhp terrain --help)"
                .to_string(),
        ),
    }
}

/// An error as one line: `"cannot read PATH: ..."` errors (field `file`) name their file already.
fn line(e: TerrainFileError) -> String {
    if e.field == "file" {
        e.message
    } else {
        e.to_string()
    }
}

/// Prints a line on stdout; a closed stdout (`| head`) is not an error worth a panic.
fn print_line(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout().lock(), "{line}");
}

/// One line about a valid terrain.
fn summary(t: &Terrain) -> String {
    format!(
        "{}: {} contact patches, max slope {:.2} deg",
        t.name,
        t.patches.len(),
        t.max_slope().to_degrees()
    )
}

fn generate(a: &GenerateArgs) -> Result<(), String> {
    let kind = a.kind;
    let seed = match a.seed {
        Some(s) => s,
        None if kind == GeneratorKind::Flat => 0,
        None => return Err(format!("terrain generate --kind {kind} needs --seed S")),
    };
    let steps = a.steps.unwrap_or_else(|| kind.default_steps());
    if steps < kind.min_steps() {
        return Err(format!(
            "--steps {steps}: {kind} terrains need at least {} contact patches",
            kind.min_steps()
        ));
    }
    let draw = match (a.slope_draw, kind) {
        (Some(d), GeneratorKind::LargeSlope) => d,
        (Some(_), _) => return Err(format!("--slope-draw: {kind} terrains have no large slope")),
        (None, GeneratorKind::LargeSlope) => {
            let d = first_possible_slope_draw(KinematicModel::talos(), seed, steps).ok_or_else(|| {
                format!(
                    "seed {seed}: none of the first {MAX_SLOPE_DRAWS} slope draws leaves a double support at every step (see lgrhp terrain stances; --slope-draw 0 writes the first anyway)"
                )
            })?;
            if d > 0 {
                eprintln!(
                    "lgrhp: seed {seed}: slope draws 0..{} leave a step with no double support (no plan could cross them); using draw {d} (--slope-draw 0 for the first)",
                    d - 1
                );
            }
            d
        }
        (None, _) => 0,
    };
    let mut file = generate_file_with_draw(kind, seed, steps, draw);
    if let Some(name) = &a.name {
        file.name = name.clone();
    }
    if let Some(d) = &a.description {
        file.description = Some(d.clone());
    }
    let terrain = file
        .validate()
        .map_err(|e| format!("generated terrain: {e}"))?;
    match &a.out {
        Some(out) => {
            file.write(out).map_err(line)?;
            eprintln!("lgrhp: wrote {}: {}", out.display(), summary(&terrain));
        }
        None => print_line(&file.to_json_pretty()),
    }
    Ok(())
}

fn validate(a: &SpecsArgs) -> Result<(), String> {
    if a.specs.is_empty() {
        return Err("terrain validate needs at least one terrain file".to_string());
    }
    let errors = for_each_terrain(&a.specs, |source, file, errors| match file.validate() {
        Ok(t) => print_line(&format!("{source}: ok: {}", summary(&t))),
        Err(e) => errors.push(format!("{source}: {e}")),
    });
    last_error(errors)
}

/// Calls `f(source, file, errors)` for every terrain of `specs` (files, directories, globs,
/// manifests); problems reading them are collected in the returned list, in order.
fn for_each_terrain(
    specs: &[String],
    mut f: impl FnMut(&str, &TerrainFile, &mut Vec<String>),
) -> Vec<String> {
    let mut errors: Vec<String> = Vec::new();
    for spec in specs {
        let items = match resolve_spec(spec) {
            Ok(items) => items,
            Err(e) => {
                errors.push(line(e));
                continue;
            }
        };
        for item in items {
            match item {
                SpecItem::File(path) => {
                    let label = path.display().to_string();
                    match TerrainFile::read(&path) {
                        Ok(file) => f(&label, &file, &mut errors),
                        // "cannot read PATH: ..." names the file already.
                        Err(e) if e.field == "file" => errors.push(e.message),
                        Err(e) => errors.push(format!("{label}: {e}")),
                    }
                }
                SpecItem::Manifest(path, split) => {
                    match Manifest::read(&path)
                        .and_then(|m| m.sources(split.unwrap_or_else(|| m.default_split())))
                    {
                        Ok(list) => {
                            for (source, file) in list {
                                f(&source, &file, &mut errors);
                            }
                        }
                        Err(e) => errors.push(line(e)),
                    }
                }
            }
        }
    }
    errors
}

/// One line per problem: all but the last on stderr here, the last as the command's error.
fn last_error(mut errors: Vec<String>) -> Result<(), String> {
    match errors.pop() {
        None => Ok(()),
        Some(last) => {
            for e in &errors {
                eprintln!("lgrhp: {e}");
            }
            Err(last)
        }
    }
}

/// `lgrhp terrain stances`: the largest-margin double support of every step ([`lgrhp_ocp::stance`]).
/// Exit 0 when every terrain has room at every step, 1 when some step has none, 2 for bad input.
fn stances(a: &StancesArgs) -> Result<(), String> {
    let specs = &a.terrains.specs;
    if specs.is_empty() {
        return Err("terrain stances needs at least one terrain file".to_string());
    }
    let each = a.each;
    let model = KinematicModel::talos();
    let mut impossible = 0usize;
    let mut total = 0usize;
    let errors = for_each_terrain(specs, |source, file, errors| {
        let t = match file.validate() {
            Ok(t) => t,
            Err(e) => return errors.push(format!("{source}: {e}")),
        };
        total += 1;
        let st = terrain_stances(model, &t);
        if each {
            for s in &st {
                print_line(&format!("{source}: {}", describe(s)));
            }
        }
        let bad: Vec<&StepStance> = st.iter().filter(|s| s.margin() < 0.0).collect();
        if bad.is_empty() {
            if let Some(w) = worst_stance(&st) {
                print_line(&format!("{source}: ok: least margin {}", describe(w)));
            }
        } else {
            impossible += 1;
            for b in bad {
                print_line(&format!(
                    "{source}: IMPOSSIBLE: no double support at {}: no plan can take that step",
                    describe_step(b)
                ));
            }
        }
    });
    last_error(errors)?;
    if impossible > 0 {
        eprintln!(
            "lgrhp: {impossible} of {total} terrains have a step with no double support (margin < 0)"
        );
        std::process::exit(1);
    }
    Ok(())
}

/// `the start` or `step K`.
fn step_name(s: &StepStance) -> String {
    match s.step {
        None => "the start".to_string(),
        Some(k) => format!("step {k}"),
    }
}

/// `+0.0123 m`, or why there is no stance.
fn margin_text(s: &StepStance) -> String {
    match &s.stance {
        Ok(st) => format!("{:+.4} m", st.margin),
        Err(e) => e.to_string(),
    }
}

/// `step K (left on A, right on B; best margin -0.0123 m)`.
fn describe_step(s: &StepStance) -> String {
    let what = match &s.stance {
        Ok(_) => format!("best margin {}", margin_text(s)),
        Err(_) => margin_text(s),
    };
    format!(
        "{} (left on {}, right on {}; {what})",
        step_name(s),
        s.left_patch,
        s.right_patch
    )
}

/// `+0.0123 m at step K (left on A, right on B)`.
fn describe(s: &StepStance) -> String {
    format!(
        "{} at {} (left on {}, right on {})",
        margin_text(s),
        step_name(s),
        s.left_patch,
        s.right_patch
    )
}

fn suite(a: &SuiteArgs) -> Result<(), String> {
    let (split, out) = (a.split, a.out.display());
    let m = Manifest::read(&a.manifest).map_err(line)?;
    let dir = &a.out;
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {out}: {e}"))?;
    let seeds = m.seeds(split);
    for &seed in &seeds {
        let file = m.generate(seed).map_err(|e| e.to_string())?;
        file.validate()
            .map_err(|e| format!("{}: generated terrain: {e}", file.name))?;
        let path = dir.join(format!("{}.json", file.name));
        file.write(&path).map_err(line)?;
    }
    eprintln!(
        "lgrhp: wrote {} {} terrains of suite {} ({} split) to {out}",
        seeds.len(),
        m.kind,
        m.suite,
        split
    );
    Ok(())
}
