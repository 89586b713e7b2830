//! What the examples share: their output goes through fallible writes to stdout, and a reader
//! that goes away (`cargo run --example plan ... | head -c 10`) ends the example quietly.

/// `result`, except that an error from writing to a closed pipe (`BrokenPipe`, anywhere in the
/// error's chain) becomes a clean exit: the reader has what it wanted, as with Unix tools that
/// end on `SIGPIPE`.
pub fn quiet_on_broken_pipe(result: anyhow::Result<()>) -> anyhow::Result<()> {
    match result {
        Err(e) if veer::experiments::is_broken_pipe(e.as_ref()) => Ok(()),
        r => r,
    }
}
