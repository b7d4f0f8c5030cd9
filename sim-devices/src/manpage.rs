//! Man pages from a binary's clap [`clap::Command`] (`clap_mangen`), for the Debian package:
//! `podsim --generate-man-pages DIR` (hidden; `packaging/build-deb.sh` calls it) writes
//! `podsim.1` and `podsim-SUB.1` into `DIR`. The same as `podd::manpage` (podsim cannot depend
//! on podd, which depends on podsim).

use std::path::Path;

/// The hidden option that asks a binary for its man pages.
const FLAG: &str = "--generate-man-pages";

/// The directory of `BIN --generate-man-pages DIR`, when that is the whole command line.
pub(crate) fn requested() -> Option<std::path::PathBuf> {
    let args: Vec<_> = std::env::args_os().skip(1).collect();
    match args.as_slice() {
        [flag, dir] if flag == FLAG => Some(dir.into()),
        _ => None,
    }
}

/// Write the man page of `cmd` as `NAME.SECTION` into `dir`, and one `NAME-SUB.SECTION` per
/// (visible) subcommand, recursively (as `clap_mangen::generate_to`, with a section); returns
/// the files written.
pub(crate) fn write_all(
    cmd: clap::Command,
    section: &'static str,
    dir: &Path,
) -> std::io::Result<Vec<std::path::PathBuf>> {
    fn generate(
        cmd: clap::Command,
        section: &'static str,
        dir: &Path,
        written: &mut Vec<std::path::PathBuf>,
    ) -> std::io::Result<()> {
        for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()).cloned() {
            generate(sub, section, dir, written)?;
        }
        written.push(clap_mangen::Man::new(cmd).section(section).generate_to(dir)?);
        Ok(())
    }
    std::fs::create_dir_all(dir)?;
    let mut cmd = cmd.disable_help_subcommand(true);
    cmd.build();
    let mut written = Vec::new();
    generate(cmd, section, dir, &mut written)?;
    Ok(written)
}
