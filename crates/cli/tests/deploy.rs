//! The cluster manifests in `deploy/` against the image the Dockerfile builds and the CLI: every path
//! a job's command uses exists in the image's layout, every flag is accepted (the command is run
//! with `--dry-run` through a wrapper `lgrhp` on the PATH), and the shard count matches the job's.
//! Then the Indexed Job's semantics for real, as processes: N shards with `JOB_COMPLETION_INDEX`
//! 0..N−1, one killed (SIGKILL) in the middle of its shard and started again, merged: the same data
//! set as one unsharded run, byte for byte.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{root, text, BIN};

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lgrhp_deploy_{}_{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `COPY --from=build /src/X /app/Y` of the Dockerfile's run stage: (image path, repository path).
fn image_layout() -> Vec<(String, PathBuf)> {
    let docker = std::fs::read_to_string(root().join("Dockerfile")).unwrap();
    let mut out = Vec::new();
    for line in docker.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        if let ["COPY", "--from=build", src, dst] = words[..] {
            if let Some(rel) = src.strip_prefix("/src/") {
                out.push((dst.to_string(), root().join(rel)));
            }
        }
    }
    assert!(
        docker.lines().any(|l| l.trim() == "WORKDIR /app"),
        "the Dockerfile's run stage works in /app"
    );
    out
}

/// A directory laid out as the image's `/app`: a symlink per `COPY` into `/app`.
fn fake_app(dir: &Path) -> PathBuf {
    let app = dir.join("app");
    std::fs::create_dir_all(&app).unwrap();
    let layout = image_layout();
    assert!(
        layout.iter().any(|(d, _)| d == "/app/terrains"),
        "the image has /app/terrains: {layout:?}"
    );
    for (dst, src) in layout {
        if let Some(name) = dst.strip_prefix("/app/") {
            assert!(
                src.exists(),
                "the Dockerfile copies {} (missing)",
                src.display()
            );
            std::os::unix::fs::symlink(&src, app.join(name)).unwrap();
        }
    }
    app
}

/// A directory holding `lgrhp`: the binary with `--dry-run` appended to its arguments.
fn dry_run_path(dir: &Path) -> String {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let wrapper = bin.join("lgrhp");
    std::fs::write(
        &wrapper,
        format!("#!/bin/sh\nexec '{BIN}' \"$@\" --dry-run\n"),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).unwrap();
    format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    )
}

/// The value of `key: value` (first occurrence, comment stripped) in a YAML text.
fn yaml_value<'a>(yaml: &'a str, key: &str) -> &'a str {
    yaml.lines()
        .find_map(|l| l.trim().strip_prefix(&format!("{key}:")))
        .map(|v| v.split('#').next().unwrap_or("").trim())
        .unwrap_or_else(|| panic!("no `{key}:` in the manifest"))
}

/// The folded scalar (`- >-`) under `args:`, joined with spaces.
fn yaml_args(yaml: &str) -> String {
    let lines: Vec<&str> = yaml.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.trim() == "- >-")
        .expect("args: - >- block");
    let indent = |l: &str| l.len() - l.trim_start().len();
    let body = indent(lines[start + 1]);
    lines[start + 1..]
        .iter()
        .take_while(|l| !l.trim().is_empty() && indent(l) >= body)
        .map(|l| l.trim())
        .collect::<Vec<_>>()
        .join(" ")
}

fn shard_count(command: &str) -> usize {
    let rest = command
        .split("--shard")
        .nth(1)
        .unwrap_or_else(|| panic!("no --shard in {command}"));
    let word = rest.split_whitespace().next().unwrap().trim_matches('"');
    word.strip_prefix("env:")
        .unwrap_or_else(|| panic!("the shard comes from the environment: {word}"))
        .parse()
        .unwrap()
}

#[test]
fn the_kubernetes_job_runs_in_the_image_with_the_clis_flags() {
    let d = scratch("k8s");
    let yaml = std::fs::read_to_string(root().join("deploy/k8s-dataset-job.yaml")).unwrap();
    assert_eq!(yaml_value(&yaml, "completionMode"), "Indexed");
    assert_eq!(yaml_value(&yaml, "restartPolicy"), "Never");
    let completions: usize = yaml_value(&yaml, "completions").parse().unwrap();
    let parallelism: usize = yaml_value(&yaml, "parallelism").parse().unwrap();
    assert!(parallelism <= completions);
    let command = yaml_args(&yaml);
    assert!(command.starts_with("lgrhp dataset generate"), "{command}");
    assert_eq!(shard_count(&command), completions, "{command}");
    let mount = yaml_value(&yaml, "- {name: data, mountPath");
    let mount = mount.trim_end_matches('}').trim();
    // every absolute path is in the image (/app/...) or on the job's volume
    for word in command.split_whitespace().filter(|w| w.starts_with('/')) {
        assert!(
            word.starts_with("/app/") || word.starts_with(&format!("{mount}/")),
            "{word}: neither in the image's /app nor on the volume {mount}"
        );
    }

    let app = fake_app(&d);
    let data = d.join("data");
    std::fs::create_dir_all(&data).unwrap();
    let local = command
        .replace("/app/", &format!("{}/", app.display()))
        .replace(&format!("{mount}/"), &format!("{}/", data.display()));
    for index in [0, completions - 1] {
        let o = Command::new("sh")
            .args(["-c", &local])
            .current_dir(&app)
            .env("PATH", dry_run_path(&d))
            .env("JOB_COMPLETION_INDEX", index.to_string())
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "the job's command fails in the image's layout ({local}): {}",
            text(&o.stderr)
        );
        let out = text(&o.stdout);
        assert!(
            out.contains(&format!("shard {index}/{completions} would roll out")),
            "{out}"
        );
        assert!(!out.contains("seeds none"), "{out}");
        assert!(out.contains(&format!("cs1-shard-{index}")), "{out}");
    }
    assert_eq!(
        std::fs::read_dir(&data).unwrap().count(),
        0,
        "a dry run writes nothing"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_slurm_script_runs_with_the_clis_flags() {
    let d = scratch("slurm");
    let script = root().join("deploy/slurm-dataset.sh");
    let out_prefix = d.join("cs2");
    let o = Command::new("bash")
        .arg(&script)
        .args([
            root().join("terrains/cs2/manifest.json").to_str().unwrap(),
            out_prefix.to_str().unwrap(),
            "4",
        ])
        .env("PATH", dry_run_path(&d))
        .env_remove("LGRHP_IMAGE")
        .env("SLURM_ARRAY_TASK_ID", "3")
        .env("SLURM_CPUS_PER_TASK", "2")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(
        out.contains("shard 3/4 would roll out 20 of the 80"),
        "{out}"
    );
    assert!(out.contains("cs2-shard-3"), "{out}");
    let _ = std::fs::remove_dir_all(&d);
}

/// 6 flat terrains, 2 cycles of a 2-step horizon each.
const TINY: [&str; 10] = [
    "--kind",
    "flat",
    "--episodes",
    "6",
    "--seed",
    "7",
    "--cycles",
    "2",
    "--lookahead",
    "2",
];

fn generate(out: &Path, index: Option<usize>) -> Command {
    let mut c = Command::new(BIN);
    c.args(["dataset", "generate"])
        .args(TINY)
        .args(["--out", out.to_str().unwrap(), "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if let Some(i) = index {
        c.args(["--shard", "env:2"])
            .env("JOB_COMPLETION_INDEX", i.to_string());
    }
    c
}

fn parts(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("parts"))
        .map(|r| {
            r.filter_map(Result::ok)
                .filter(|e| e.file_name().to_string_lossy().ends_with(".json"))
                .count()
        })
        .unwrap_or(0)
}

fn must(o: Output, what: &str) {
    assert!(o.status.success(), "{what}: {}", text(&o.stderr));
}

#[test]
fn an_indexed_job_with_a_killed_pod_merges_to_the_single_run() {
    let d = scratch("indexed");
    let single = d.join("single");
    must(generate(&single, None).output().unwrap(), "single run");

    let shard = |i: usize| d.join(format!("cs1-shard-{i}"));
    // pod 0 is killed once it has finished one of its three terrains, then runs again
    let mut pod0 = generate(&shard(0), Some(0)).spawn().unwrap();
    let start = Instant::now();
    while parts(&shard(0)) == 0 {
        assert!(
            pod0.try_wait().unwrap().is_none(),
            "pod 0 ended before it was killed"
        );
        assert!(start.elapsed() < Duration::from_secs(300), "pod 0 is stuck");
        std::thread::sleep(Duration::from_millis(2));
    }
    pod0.kill().unwrap();
    pod0.wait().unwrap();
    let left = parts(&shard(0));
    assert!(
        left < 3,
        "pod 0 finished its shard before the kill ({left} parts)"
    );
    must(generate(&shard(1), Some(1)).output().unwrap(), "pod 1");
    let again = generate(&shard(0), Some(0)).output().unwrap();
    must(again, "pod 0 restarted");
    assert_eq!(parts(&shard(0)), 3);

    let merged = d.join("merged");
    let o = Command::new(BIN)
        .args(["dataset", "merge", "--out", merged.to_str().unwrap()])
        .args([shard(0), shard(1)])
        .output()
        .unwrap();
    must(o, "merge");
    assert_eq!(
        std::fs::read(merged.join("data.safetensors")).unwrap(),
        std::fs::read(single.join("data.safetensors")).unwrap(),
        "the merged shards differ from the single run"
    );
    let _ = std::fs::remove_dir_all(&d);
}
