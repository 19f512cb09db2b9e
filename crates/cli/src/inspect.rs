//! `wsmap inspect OUT.mcap`: summary, channels, message counts, the job it came from.

use std::path::PathBuf;

use clap::Args;

use crate::output::{program, shell_word};
use crate::CliError;

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// An MCAP file written by `wsmap run`.
    pub file: PathBuf,
    /// Also print the job file it came from.
    #[arg(long)]
    pub job: bool,
}

pub fn run(args: &InspectArgs) -> Result<(), CliError> {
    let s = wsmap_mcap::inspect(&args.file).map_err(CliError::McapInput)?;
    outln!("{}", args.file.display());
    let run = s.metadata(wsmap_mcap::METADATA_RUN);
    if let Some(r) = run {
        for k in [
            "wsmap_version",
            "mechanism",
            "sampler",
            "svd_backend",
            "threads",
            "host",
            "start_time",
            "complete",
        ] {
            if let Some(v) = r.get(k) {
                outln!("  {k:<14} {v}");
            }
        }
    }
    outln!("channels:");
    for (topic, schema, count) in &s.channels {
        outln!("  {topic:<32} {schema:<28} {count} messages");
    }
    outln!(
        "statistics: {} messages, {} chunks",
        s.statistics.message_count,
        s.statistics.chunk_count
    );
    if s.unverified_crcs.is_empty() {
        outln!("integrity: {} CRCs verified", s.verified_crcs);
    } else {
        // A CRC of 0 means "not computed" (MCAP spec): valid, but those bytes are unchecked.
        outln!(
            "integrity: {} CRCs verified; not recorded (0), so not verified: {}",
            s.verified_crcs,
            s.unverified_crcs.join(", ")
        );
    }
    if let Some(sum) = s.metadata(wsmap_mcap::METADATA_SUMMARY) {
        outln!("summary:");
        for (k, v) in sum {
            outln!("  {k:<26} {v}");
        }
    }
    if args.job {
        if let Some(j) = run.and_then(|r| r.get("job")) {
            outln!("job:\n{j}");
        }
    } else if run.is_some_and(|r| r.contains_key("job")) {
        outln!(
            "(the job file is stored in the metadata: `{} inspect {} --job` prints it)",
            program(),
            shell_word(&args.file.to_string_lossy())
        );
    }
    Ok(())
}
