//! `lgrhp terrain`: generate terrain files, validate them, and write the terrains of a suite.

use std::path::Path;

use lgrhp_ocp::robot::KinematicModel;
use lgrhp_ocp::stance::{
    first_possible_slope_draw, terrain_stances, worst_stance, StepStance, MAX_SLOPE_DRAWS,
};
use lgrhp_terrain::file::{Terrain, TerrainFile, TerrainFileError};
use lgrhp_terrain::suite::generate_file_with_draw;
use lgrhp_terrain::suite::{resolve_spec, SpecItem};
use lgrhp_terrain::{GeneratorKind, Manifest, Split};

const USAGE: &str = "\
lgrhp terrain: terrain files (format: schemas/terrain.schema.json, terrains/README.md)

USAGE:
    lgrhp terrain generate --kind moderate|large-slope|flat [--seed S] [--steps N]
                           [--name NAME] [--description TEXT] [--out FILE] [--slope-draw D]
        generate a terrain file (stdout without --out); --seed is needed but for flat;
        --steps defaults to 40 (moderate, flat) or 12 (large-slope). large-slope takes the
        seed's first slope draw whose every step has a double support (see stances below);
        --slope-draw D forces draw D (0: the seed's first draw, crossable or not)
    lgrhp terrain validate TERRAIN...
        check terrain files; TERRAIN is a file, a directory, a glob ('dir/cs1-*.json') or a
        manifest (its validation split, or MANIFEST#train|#validation|#test|#all); one line per terrain
    lgrhp terrain stances TERRAIN... [--each]
        can each step be taken at all? the largest-margin double support of every step (both
        feet's CoM polytopes and height rows, reachability both ways, feet inside their patches;
        an LP): one line per terrain with its least margin, or IMPOSSIBLE and the step with no
        double support; --each prints every step. Exit 1 if some terrain has such a step
    lgrhp terrain suite MANIFEST --out DIR [--split train|validation|test|all]
        regenerate the terrains of a suite from their seeds into DIR (default split: all)

Exit status: 0 on success, 2 for bad input or an invalid terrain (one 'lgrhp: ...' line each).
";

/// Runs `lgrhp terrain ARGS` (ARGS without the `terrain`). Diagnostics that are not the final error are
/// printed on stderr here; the final error is returned as one line.
pub fn run(args: &[String]) -> Result<(), String> {
    match args.first().map(String::as_str) {
        Some("generate") => generate(&args[1..]),
        Some("validate") => validate(&args[1..]),
        Some("suite") => suite(&args[1..]),
        Some("stances") => stances(&args[1..]),
        Some("-h") | Some("--help") | Some("help") => {
            print!("{USAGE}");
            Ok(())
        }
        None => Err(
            "terrain needs a command: generate, validate, stances or suite (see lgrhp terrain --help)"
                .to_string(),
        ),
        Some(c) => Err(format!(
            "unknown terrain command '{c}': expected generate, validate, stances or suite (see lgrhp terrain --help)"
        )),
    }
}

/// Options `--NAME VALUE` and positional arguments, in order; `flags` are the options taking a value.
struct Parsed {
    options: Vec<(String, String)>,
    positional: Vec<String>,
    /// Options without a value that were given.
    switches: Vec<String>,
}

fn parse(args: &[String], flags: &[&str], command: &str) -> Result<Parsed, String> {
    parse_with_switches_and_flags(args, flags, &[], command)
}

fn parse_with_switches(
    args: &[String],
    switches: &[&str],
    command: &str,
) -> Result<Parsed, String> {
    parse_with_switches_and_flags(args, &[], switches, command)
}

fn parse_with_switches_and_flags(
    args: &[String],
    flags: &[&str],
    switch_names: &[&str],
    command: &str,
) -> Result<Parsed, String> {
    let mut options = Vec::new();
    let mut positional = Vec::new();
    let mut switches = Vec::new();
    let mut i = 0;
    while i < args.len() {
        let a = &args[i];
        if switch_names.contains(&a.as_str()) {
            switches.push(a.clone());
            i += 1;
        } else if flags.contains(&a.as_str()) {
            let Some(v) = args.get(i + 1) else {
                return Err(format!("{a} needs a value"));
            };
            if options.iter().any(|(k, _)| k == a) {
                return Err(format!("{a} given twice"));
            }
            options.push((a.clone(), v.clone()));
            i += 2;
        } else if a.starts_with("--") {
            return Err(format!(
                "unknown option {a} for terrain {command} (see lgrhp terrain --help)"
            ));
        } else {
            positional.push(a.clone());
            i += 1;
        }
    }
    Ok(Parsed {
        options,
        positional,
        switches,
    })
}

impl Parsed {
    fn get(&self, name: &str) -> Option<&str> {
        self.options
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }
}

fn wants_help(args: &[String]) -> bool {
    args.iter().any(|a| a == "-h" || a == "--help")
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

fn generate(args: &[String]) -> Result<(), String> {
    if wants_help(args) {
        print!("{USAGE}");
        return Ok(());
    }
    let p = parse(
        args,
        &[
            "--kind",
            "--seed",
            "--steps",
            "--name",
            "--description",
            "--out",
            "--slope-draw",
        ],
        "generate",
    )?;
    if let Some(extra) = p.positional.first() {
        return Err(format!("terrain generate: unexpected argument '{extra}'"));
    }
    let kind: GeneratorKind = p
        .get("--kind")
        .ok_or("terrain generate needs --kind moderate|large-slope|flat")?
        .parse()?;
    let seed = match p.get("--seed") {
        Some(s) => s
            .parse::<u64>()
            .map_err(|_| format!("--seed needs a non-negative integer, got '{s}'"))?,
        None if kind == GeneratorKind::Flat => 0,
        None => return Err(format!("terrain generate --kind {kind} needs --seed S")),
    };
    let steps = match p.get("--steps") {
        Some(s) => s
            .parse::<usize>()
            .map_err(|_| format!("--steps needs a positive integer, got '{s}'"))?,
        None => kind.default_steps(),
    };
    if steps < kind.min_steps() {
        return Err(format!(
            "--steps {steps}: {kind} terrains need at least {} contact patches",
            kind.min_steps()
        ));
    }
    let draw = match (p.get("--slope-draw"), kind) {
        (Some(d), GeneratorKind::LargeSlope) => d
            .parse::<usize>()
            .map_err(|_| format!("--slope-draw needs a non-negative integer, got '{d}'"))?,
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
    if let Some(name) = p.get("--name") {
        file.name = name.to_string();
    }
    if let Some(d) = p.get("--description") {
        file.description = Some(d.to_string());
    }
    let terrain = file
        .validate()
        .map_err(|e| format!("generated terrain: {e}"))?;
    match p.get("--out") {
        Some(out) => {
            file.write(Path::new(out)).map_err(line)?;
            eprintln!("lgrhp: wrote {out}: {}", summary(&terrain));
        }
        None => print_line(&file.to_json_pretty()),
    }
    Ok(())
}

fn validate(args: &[String]) -> Result<(), String> {
    if wants_help(args) {
        print!("{USAGE}");
        return Ok(());
    }
    let p = parse(args, &[], "validate")?;
    if p.positional.is_empty() {
        return Err("terrain validate needs at least one terrain file".to_string());
    }
    let errors = for_each_terrain(&p.positional, |source, file, errors| {
        match file.validate() {
            Ok(t) => print_line(&format!("{source}: ok: {}", summary(&t))),
            Err(e) => errors.push(format!("{source}: {e}")),
        }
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
fn stances(args: &[String]) -> Result<(), String> {
    if wants_help(args) {
        print!("{USAGE}");
        return Ok(());
    }
    let p = parse_with_switches(args, &["--each"], "stances")?;
    if p.positional.is_empty() {
        return Err("terrain stances needs at least one terrain file".to_string());
    }
    let each = p.switches.iter().any(|s| s == "--each");
    let model = KinematicModel::talos();
    let mut impossible = 0usize;
    let mut total = 0usize;
    let errors = for_each_terrain(&p.positional, |source, file, errors| {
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

fn suite(args: &[String]) -> Result<(), String> {
    if wants_help(args) {
        print!("{USAGE}");
        return Ok(());
    }
    let p = parse(args, &["--out", "--split"], "suite")?;
    let [manifest] = p.positional.as_slice() else {
        return Err("terrain suite needs one MANIFEST (and --out DIR)".to_string());
    };
    let out = p.get("--out").ok_or("terrain suite needs --out DIR")?;
    let split: Split = p.get("--split").unwrap_or("all").parse()?;
    let m = Manifest::read(Path::new(manifest)).map_err(line)?;
    let dir = Path::new(out);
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
