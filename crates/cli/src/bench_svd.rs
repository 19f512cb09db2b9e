//! `wsmap bench svd` (filled in with the SVD backend comparison).

use clap::Args;

use crate::CliError;

#[derive(Args, Debug)]
pub struct SvdBenchArgs {}

pub fn run(_args: &SvdBenchArgs) -> Result<(), CliError> {
    Err(CliError::Usage(
        "wsmap bench svd: not available in this build".into(),
    ))
}
