//! `--shard auto` from a Slurm job array's and a Kubernetes Indexed Job's environment, and the
//! shard in the default output name.

use std::process::Command;

use crate::common::{robot_job, root, tmpdir};

fn run_env(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_wsmap"));
    cmd.args(args).current_dir(root());
    for k in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_MAX",
        "SLURM_ARRAY_TASK_STEP",
        "JOB_COMPLETION_INDEX",
        "WSMAP_SHARDS",
    ] {
        cmd.env_remove(k);
    }
    cmd.envs(env.iter().copied());
    cmd.output().unwrap()
}

#[test]
fn auto_shards_come_from_the_scheduler_and_name_the_output() {
    let dir = tmpdir("shard-auto");
    let job = robot_job(
        dir.join("j.toml"),
        "ur5",
        &format!(
            "[sampler]\nkind = \"sobol\"\ncount = 1000\n[output]\npath = {:?}\n",
            dir.join("j.mcap")
        ),
    );
    let j = job.to_str().unwrap();
    let slurm = [
        ("SLURM_ARRAY_TASK_ID", "1"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
    ];
    let o = run_env(&["run", j, "--shard", "auto", "--quiet"], &slurm);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("j.shard-1-of-4.mcap");
    let ins = run_env(&["inspect", out.to_str().unwrap()], &[]);
    let text = String::from_utf8_lossy(&ins.stdout);
    assert!(
        ins.status.success(),
        "{}",
        String::from_utf8_lossy(&ins.stderr)
    );
    // Shard 1 of 4 of 1000 rows: [250, 500).
    assert!(text.contains("configurations             250"), "{text}");

    let k8s = [("JOB_COMPLETION_INDEX", "3"), ("WSMAP_SHARDS", "4")];
    let o = run_env(&["run", j, "--shard", "auto", "--quiet"], &k8s);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("j.shard-3-of-4.mcap").exists());

    let o = run_env(&["run", j, "--shard", "auto", "--quiet"], &[]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("--shard auto") && e.contains("SLURM_ARRAY_TASK_ID"),
        "{e}"
    );
}
