//! The Kubernetes manifests in scripts/k8s (docs/cluster.md), which no test runs on a cluster:
//! the fields wsmap depends on. The Indexed Job runs one shard per completion index (completions
//! = parallelism = `--shards`, `--shard auto`, which reads JOB_COMPLETION_INDEX) into the names
//! `wsmap merge` takes, on a PersistentVolumeClaim that the merge Job mounts and reads every
//! shard from.

use yaml_rust2::{Yaml, YamlLoader};

use crate::common::root;

fn load(name: &str) -> Vec<Yaml> {
    let path = root().join("scripts/k8s").join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    YamlLoader::load_from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn str_of<'a>(y: &'a Yaml, what: &str) -> &'a str {
    y.as_str()
        .unwrap_or_else(|| panic!("{what}: want a string, got {y:?}"))
}

/// The one document of `kind`.
fn kind<'a>(docs: &'a [Yaml], kind: &str) -> &'a Yaml {
    let found: Vec<&Yaml> = docs
        .iter()
        .filter(|d| d["kind"].as_str() == Some(kind))
        .collect();
    assert_eq!(found.len(), 1, "want one {kind}");
    found[0]
}

/// The single container's command (exec form: wsmap is the process that gets SIGTERM).
fn command(job: &Yaml) -> Vec<String> {
    let containers = job["spec"]["template"]["spec"]["containers"]
        .as_vec()
        .expect("containers");
    assert_eq!(containers.len(), 1);
    let cmd: Vec<String> = containers[0]["command"]
        .as_vec()
        .expect("command")
        .iter()
        .map(|a| str_of(a, "a command word").to_string())
        .collect();
    assert_eq!(cmd[0], "wsmap", "wsmap itself, not a shell: {cmd:?}");
    cmd
}

/// The value after `flag`.
fn after<'a>(cmd: &'a [String], flag: &str) -> &'a str {
    let i = cmd
        .iter()
        .position(|a| a == flag)
        .unwrap_or_else(|| panic!("no {flag} in {cmd:?}"));
    &cmd[i + 1]
}

/// The mount path of the volume backed by a PersistentVolumeClaim, and the claim's name.
fn claim_mount(job: &Yaml) -> (String, String) {
    let pod = &job["spec"]["template"]["spec"];
    let volumes = pod["volumes"].as_vec().expect("volumes");
    let (volume, claim) = volumes
        .iter()
        .find_map(|v| {
            let claim = v["persistentVolumeClaim"]["claimName"].as_str()?;
            Some((str_of(&v["name"], "volume name"), claim))
        })
        .expect("a persistentVolumeClaim volume");
    let mounts = pod["containers"][0]["volumeMounts"]
        .as_vec()
        .expect("volumeMounts");
    let mount = mounts
        .iter()
        .find(|m| m["name"].as_str() == Some(volume))
        .unwrap_or_else(|| panic!("volume {volume} is not mounted"));
    let path = str_of(&mount["mountPath"], "mountPath").trim_end_matches('/');
    (path.to_string(), claim.to_string())
}

#[test]
fn indexed_job_and_merge_job_agree_with_wsmap() {
    let docs = load("indexed-job.yaml");
    let job = kind(&docs, "Job");
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let cmd = command(job);
    assert_eq!(&cmd[1], "run", "{cmd:?}");
    assert_eq!(after(&cmd, "--shard"), "auto", "{cmd:?}");
    let n: i64 = after(&cmd, "--shards").parse().unwrap();
    assert!(n >= 2);
    assert_eq!(
        spec["completions"].as_i64(),
        Some(n),
        "completions vs --shards {n}"
    );
    assert_eq!(
        spec["parallelism"].as_i64(),
        Some(n),
        "parallelism vs --shards {n}"
    );
    // wsmap's threads are the CPUs the pod asks for (a CPU limit is no affinity).
    let cpu = &spec["template"]["spec"]["containers"][0]["resources"]["requests"]["cpu"];
    assert_eq!(after(&cmd, "--threads"), str_of(cpu, "requests.cpu"));

    // Shard K goes to DIR/STEM.shard-K-of-N.mcap on the claim, K from the completion index.
    let (mount, claim) = claim_mount(job);
    let out = after(&cmd, "-o");
    let stem = out
        .strip_prefix(&format!("{mount}/"))
        .and_then(|o| o.strip_suffix(&format!(".shard-$(JOB_COMPLETION_INDEX)-of-{n}.mcap")))
        .unwrap_or_else(|| {
            panic!("-o {out}: want {mount}/STEM.shard-$(JOB_COMPLETION_INDEX)-of-{n}.mcap")
        });
    assert!(!stem.is_empty() && !stem.contains('/'), "{out}");
    let pvc = kind(&docs, "PersistentVolumeClaim");
    assert_eq!(pvc["metadata"]["name"].as_str(), Some(claim.as_str()));
    let modes = pvc["spec"]["accessModes"].as_vec().expect("accessModes");
    assert!(
        modes.iter().any(|m| m.as_str() == Some("ReadWriteMany")),
        "pods on several nodes write the claim: {modes:?}"
    );

    // The merge Job reads every shard, in order, from the same claim.
    let merge_docs = load("merge-job.yaml");
    let merge = kind(&merge_docs, "Job");
    assert_eq!(merge["apiVersion"].as_str(), Some("batch/v1"));
    let mcmd = command(merge);
    assert_eq!(&mcmd[1], "merge", "{mcmd:?}");
    let (mmount, mclaim) = claim_mount(merge);
    assert_eq!(mclaim, claim, "the merge Job mounts the shards' claim");
    let o = mcmd.iter().position(|a| a == "-o").expect("-o");
    let inputs: Vec<&str> = mcmd[2..o].iter().map(String::as_str).collect();
    let want: Vec<String> = (0..n)
        .map(|k| format!("{mmount}/{stem}.shard-{k}-of-{n}.mcap"))
        .collect();
    assert_eq!(inputs, want, "the merge Job's inputs");
    let merged = after(&mcmd, "-o");
    assert!(
        merged.starts_with(&format!("{mmount}/")),
        "the merged file {merged} is on the claim"
    );
}
