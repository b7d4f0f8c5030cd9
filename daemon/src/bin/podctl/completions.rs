//! `podctl completions SHELL`: the shell completion script for podctl (clap_complete), e.g.
//! `podctl completions bash > /etc/bash_completion.d/podctl`.

use clap_complete::Shell;

/// Writes the completion script of `cmd` for `shell` to standard output.
pub(crate) fn run(shell: Shell, cmd: &mut clap::Command) -> anyhow::Result<()> {
    // clap_complete panics on a write error: generate into memory, then write.
    let mut script = Vec::new();
    clap_complete::generate(shell, cmd, "podctl", &mut script);
    podd::stdio::write_out(&script)?;
    Ok(())
}
