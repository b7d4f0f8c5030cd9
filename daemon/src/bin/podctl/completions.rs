//! `podctl completions SHELL`: the shell completion script for podctl (clap_complete), e.g.
//! `podctl completions bash > /etc/bash_completion.d/podctl`.

use std::io::Write;

use clap_complete::Shell;

/// Writes the completion script of `cmd` for `shell` to standard output.
pub fn run(shell: Shell, cmd: &mut clap::Command) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    clap_complete::generate(shell, cmd, "podctl", &mut out);
    out.flush()?;
    Ok(())
}
