//! `lgrhp terrain`: generate terrain files, validate them, and write the terrains of a suite.

use std::path::Path;

use lgrhp_terrain::file::{Terrain, TerrainFile, TerrainFileError};
use lgrhp_terrain::suite::{resolve_spec, SpecItem};
use lgrhp_terrain::{generate_file, GeneratorKind, Manifest, Split};

const USAGE: &str = "\
lgrhp terrain: terrain files (format: schemas/terrain.schema.json, terrains/README.md)

USAGE:
    lgrhp terrain generate --kind moderate|large-slope|flat [--seed S] [--steps N]
                           [--name NAME] [--description TEXT] [--out FILE]
        generate a terrain file (stdout without --out); --seed is needed but for flat;
        --steps defaults to 40 (moderate, flat) or 12 (large-slope)
    lgrhp terrain validate TERRAIN...
        check terrain files; TERRAIN is a file, a directory, a glob ('dir/cs1-*.json') or a
        manifest (its test split, or MANIFEST#train|#test|#all); one line per terrain
    lgrhp terrain suite MANIFEST --out DIR [--split train|test|all]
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
        Some("-h") | Some("--help") | Some("help") => {
            print!("{USAGE}");
            Ok(())
        }
        None => Err(
            "terrain needs a command: generate, validate or suite (see lgrhp terrain --help)"
                .to_string(),
        ),
        Some(c) => Err(format!(
            "unknown terrain command '{c}': expected generate, validate or suite (see lgrhp terrain --help)"
        )),
    }
}

/// Options `--NAME VALUE` and positional arguments, in order; `flags` are the options taking a value.
struct Parsed {
    options: Vec<(String, String)>,
    positional: Vec<String>,
}

fn parse(args: &[String], flags: &[&str], command: &str) -> Result<Parsed, String> {
    let mut options = Vec::new();
    let mut positional = Vec::new();
    let mut i = 0;
    while i < args.len() {
        let a = &args[i];
        if flags.contains(&a.as_str()) {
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
    let mut file = generate_file(kind, seed, steps);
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
    let mut errors: Vec<String> = Vec::new();
    let check = |source: &str, file: &TerrainFile, errors: &mut Vec<String>| match file.validate() {
        Ok(t) => print_line(&format!("{source}: ok: {}", summary(&t))),
        Err(e) => errors.push(format!("{source}: {e}")),
    };
    for spec in &p.positional {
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
                        Ok(f) => check(&label, &f, &mut errors),
                        // "cannot read PATH: ..." names the file already.
                        Err(e) if e.field == "file" => errors.push(e.message),
                        Err(e) => errors.push(format!("{label}: {e}")),
                    }
                }
                SpecItem::Manifest(path, split) => {
                    match Manifest::read(&path).and_then(|m| m.sources(split)) {
                        Ok(list) => {
                            for (source, f) in list {
                                check(&source, &f, &mut errors);
                            }
                        }
                        Err(e) => errors.push(line(e)),
                    }
                }
            }
        }
    }
    // One line per problem: all but the last here, the last as the command's error.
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
