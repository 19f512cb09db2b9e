//! Paths into the repository's `data/` tree.

use std::path::{Path, PathBuf};

/// The repository (workspace) root: two levels above this crate's manifest.
pub fn repo_root() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.parent()
        .and_then(Path::parent)
        .expect("crates/test-support lies two levels below the repository root")
        .to_path_buf()
}

/// `data/<rel>` of the repository.
pub fn data(rel: &str) -> PathBuf {
    repo_root().join("data").join(rel)
}

/// `data/robots`, the shipped mechanism files.
pub fn robots_dir() -> PathBuf {
    data("robots")
}

/// `data/robots/<file>`.
pub fn robot(file: &str) -> PathBuf {
    robots_dir().join(file)
}

/// Every mechanism file (`*.toml`) of `data/robots`, sorted by name.
pub fn robots() -> Vec<PathBuf> {
    let dir = robots_dir();
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    out.sort();
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn paths_point_into_the_repository() {
        assert!(super::repo_root().join("Cargo.toml").is_file());
        assert!(super::robot("ur5.toml").is_file());
        let all = super::robots();
        assert!(all.len() >= 10, "{all:?}");
        assert!(all.windows(2).all(|w| w[0] < w[1]));
    }
}
